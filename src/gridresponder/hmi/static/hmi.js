// GridResponder HMI: live updates (server-sent events). The charts are server-side SVG,
// so nothing here needs eval. No external resources.
(function () {
  "use strict";

  // Keep what the operator is typing across a live refresh.
  function saveInputs() {
    var saved = {};
    document.querySelectorAll("#live input[type=text]").forEach(function (el) {
      if (el.id) saved[el.id] = el.value;
    });
    var a = document.activeElement;
    return { values: saved, focus: a && a.id ? a.id : null };
  }

  function restoreInputs(s) {
    Object.keys(s.values).forEach(function (id) {
      var el = document.getElementById(id);
      if (el) el.value = s.values[id];
    });
    if (s.focus) { var f = document.getElementById(s.focus); if (f) f.focus(); }
  }

  var busy = false, again = false;
  function refresh() {
    if (busy) { again = true; return; }
    busy = true;
    fetch(window.location.href, { credentials: "same-origin", headers: { "X-Live": "1" } })
      .then(function (resp) {
        if (resp.redirected && resp.url.indexOf("/login") >= 0) { window.location = resp.url; return null; }
        return resp.ok ? resp.text() : null;
      })
      .then(function (html) {
        if (!html) return;
        var doc = new DOMParser().parseFromString(html, "text/html");
        var saved = saveInputs();
        ["live", "status"].forEach(function (id) {
          var fresh = doc.getElementById(id), old = document.getElementById(id);
          if (fresh && old) old.innerHTML = fresh.innerHTML;
        });
        restoreInputs(saved);
        markLive(true);
      })
      .catch(function () { /* next event retries */ })
      .finally(function () { busy = false; if (again) { again = false; setTimeout(refresh, 50); } });
  }

  function markLive(on) {
    var dot = document.getElementById("live-dot");
    if (dot) dot.classList.toggle("on", on);
  }

  function connect() {
    if (!window.EventSource) return;
    var status = document.getElementById("status");
    var after = status ? status.dataset.lastEvent || "0" : "0";
    var es = new EventSource("/api/events/stream?after=" + encodeURIComponent(after));
    var timer = null;
    es.onopen = function () { markLive(true); };
    es.onmessage = function () {
      if (timer) clearTimeout(timer);
      timer = setTimeout(refresh, 100);
    };
    es.onerror = function () { markLive(false); };
  }

  // A rejection needs a reason: say so before the round trip.
  document.addEventListener("submit", function (ev) {
    var form = ev.target;
    var btn = ev.submitter;
    if (form.classList.contains("decide") && btn && btn.value === "reject") {
      var reason = form.querySelector("input[name=reason]");
      if (reason && !reason.value.trim()) {
        ev.preventDefault();
        reason.setCustomValidity("A rejection needs a reason.");
        reason.reportValidity();
        reason.addEventListener("input", function () { reason.setCustomValidity(""); }, { once: true });
      }
    }
  });

  connect();
})();
