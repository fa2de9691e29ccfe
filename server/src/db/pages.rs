//! Read queries behind the HTML pages.
