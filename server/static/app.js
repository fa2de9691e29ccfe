// Progressive enhancement for the glperf results pages. Everything works without this file:
// tables sort through links the server understands, filters are plain forms. This script
// sorts tables in place (instantly, without a reload) and applies filter changes at once.
(function () {
  "use strict";
  document.documentElement.classList.add("js");

  function cellValue(row, index, numeric) {
    var cell = row.children[index];
    if (!cell) return numeric ? NaN : "";
    var raw = cell.hasAttribute("data-value") ? cell.getAttribute("data-value") : cell.textContent;
    if (numeric) {
      var v = parseFloat(raw);
      return isNaN(v) ? NaN : v;
    }
    return raw.trim().toLowerCase();
  }

  function sortTable(table, th, numeric) {
    var headers = Array.prototype.slice.call(th.parentNode.children);
    var index = headers.indexOf(th);
    var current = th.getAttribute("aria-sort");
    // Numbers start fastest first, text A to Z.
    var desc = current ? current === "ascending" : numeric;
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = cellValue(a, index, numeric), y = cellValue(b, index, numeric);
      if (numeric) {
        // Rows without a value go last in both directions.
        if (isNaN(x) && isNaN(y)) return 0;
        if (isNaN(x)) return 1;
        if (isNaN(y)) return -1;
        return desc ? y - x : x - y;
      }
      return desc ? y.localeCompare(x) : x.localeCompare(y);
    });
    rows.forEach(function (r) { body.appendChild(r); });
    headers.forEach(function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", desc ? "descending" : "ascending");
  }

  document.querySelectorAll("table.sortable").forEach(function (table) {
    table.querySelectorAll("thead [data-sort]").forEach(function (el) {
      var th = el.closest("th");
      el.addEventListener("click", function (ev) {
        ev.preventDefault();
        sortTable(table, th, el.getAttribute("data-sort") === "num");
      });
    });
  });

  // Filter forms apply as soon as a selection changes.
  document.querySelectorAll("form.filters:not(.chooser)").forEach(function (form) {
    form.classList.add("auto");
    form.querySelectorAll("select").forEach(function (sel) {
      sel.addEventListener("change", function () { form.submit(); });
    });
  });
})();
