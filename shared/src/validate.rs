//! Validation of a run. Placeholder until the validation work lands.
