// GridResponder HMI: the plan decision form and the "re-check failed" notices.
// hmi.js re-renders #live on every server-sent event; this keeps the operator's drop boxes
// across those refreshes, says before the round trip that a rejection or a drop needs a
// reason, and marks a check-failed banner that arrived while the page was open.
// No inline script, no eval (the CSP forbids both), no external resources.
(function () {
  "use strict";

  var dropped = {};      // checkbox id -> checked, across live refreshes
  var seenFailed = null; // check-failed plan ids on the page when it loaded
  var freshFailed = {};  // check-failed plan ids that appeared since
  var baseTitle = document.title;

  function forms() {
    return document.querySelectorAll("form.plan-decide");
  }

  function updateForms() {
    forms().forEach(function (form) {
      var boxes = form.querySelectorAll("input[type=checkbox][name^=drop_]");
      var n = 0;
      boxes.forEach(function (box) {
        var row = box.closest("tr");
        if (row) row.classList.toggle("dropped", box.checked);
        if (box.checked) n += 1;
      });
      var approve = form.querySelector("button.approve");
      if (approve) approve.textContent = n ? "Approve without " + n + " dropped" : "Approve";
    });
  }

  function noteFailed() {
    var ids = [];
    document.querySelectorAll("[data-check-failed]").forEach(function (el) {
      ids.push(el.getAttribute("data-check-failed"));
    });
    if (seenFailed === null) seenFailed = ids.slice();
    ids.forEach(function (id) {
      if (seenFailed.indexOf(id) < 0) freshFailed[id] = true;
    });
    document.querySelectorAll("[data-check-failed]").forEach(function (el) {
      el.classList.toggle("fresh", !!freshFailed[el.getAttribute("data-check-failed")]);
    });
    document.title = (Object.keys(freshFailed).length ? "(plan not sent) " : "") + baseTitle;
  }

  function restore() {
    forms().forEach(function (form) {
      form.querySelectorAll("input[type=checkbox][name^=drop_]").forEach(function (box) {
        if (Object.prototype.hasOwnProperty.call(dropped, box.id)) box.checked = dropped[box.id];
      });
    });
    updateForms();
    noteFailed();
  }

  document.addEventListener("change", function (ev) {
    var box = ev.target;
    if (box && box.type === "checkbox" && box.closest && box.closest("form.plan-decide")) {
      dropped[box.id] = box.checked;
      updateForms();
    }
  });

  // A rejection or a drop needs a reason, and dropping everything is a rejection.
  document.addEventListener("submit", function (ev) {
    var form = ev.target;
    if (!form.classList || !form.classList.contains("plan-decide")) return;
    var btn = ev.submitter;
    var reason = form.querySelector("input[name=reason]");
    if (!btn || !reason) return;
    var boxes = form.querySelectorAll("input[type=checkbox][name^=drop_]");
    var n = form.querySelectorAll("input[type=checkbox][name^=drop_]:checked").length;
    var msg = "";
    if (btn.value === "approve" && n && n === boxes.length) {
      msg = "Dropping every command refuses the plan: reject it instead.";
    } else if (!reason.value.trim()) {
      if (btn.value === "reject") msg = "A rejection needs a reason.";
      else if (n) msg = "Dropping a command needs a reason.";
    }
    if (!msg) return;
    ev.preventDefault();
    reason.setCustomValidity(msg);
    reason.reportValidity();
    var clear = function () { reason.setCustomValidity(""); };
    reason.addEventListener("input", clear, { once: true });
    boxes.forEach(function (box) { box.addEventListener("change", clear, { once: true }); });
  });

  var live = document.getElementById("live");
  if (live && window.MutationObserver) {
    new MutationObserver(restore).observe(live, { childList: true });
  }
  restore();
})();
