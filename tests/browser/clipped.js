// Every visible element whose box leaves the viewport sideways (unless an ancestor inside the
// viewport clips or scrolls it on purpose, like the status bar's channel rates), and every
// button, link, input or badge whose text is wider than its own box (cut off): what the layout
// tests assert is empty.
() => {
  const out = [];
  const W = document.documentElement.clientWidth;
  const clippedByAncestor = (el) => {
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      if (getComputedStyle(a).overflowX === "visible") continue;
      const r = a.getBoundingClientRect();
      if (r.left >= -0.5 && r.right <= W + 0.5) return true;
    }
    return false;
  };
  const name = (el) => {
    if (el.id) return `#${el.id}`;
    const cls = typeof el.className === "string" && el.className.trim() ? `.${el.className.trim().split(/\s+/).join(".")}` : "";
    return el.tagName.toLowerCase() + cls;
  };
  for (const el of document.querySelectorAll("body *")) {
    if (el.closest("dialog:not([open])") || el.closest(".hidden") || el.closest("svg")) continue;
    const folded = el.closest("details:not([open])");
    if (folded && !el.closest("summary")) continue; // a closed menu's items are not shown
    const cs = getComputedStyle(el);
    if (cs.display === "none" || cs.visibility === "hidden") continue;
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) continue;
    if ((r.left < -0.5 || r.right > W + 0.5) && !clippedByAncestor(el)) {
      out.push(`${name(el)} spans ${r.left.toFixed(0)}..${r.right.toFixed(0)} of ${W}`);
      continue;
    }
    const interactive = el.matches("button, a, select, input, .badge, kbd");
    if (interactive && el.scrollWidth > el.clientWidth + 1 && cs.overflow !== "visible") {
      out.push(`${name(el)} text cut (${el.scrollWidth} > ${el.clientWidth})`);
    }
  }
  return out;
}
