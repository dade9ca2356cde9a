// Every error the page meets goes into its error list and the data-errors count, where a
// person sees it and a headless browser's DOM dump shows it: script errors, console.error,
// and requests the Content-Security-Policy refused (the page must make none).
(function () {
  var errors = [];
  // Rebuilds the list: errors met before <body> existed show once it does.
  function render() {
    var list = document.getElementById("errors");
    if (!list) return;
    list.textContent = "";
    errors.forEach(function (text) {
      var item = document.createElement("li");
      item.textContent = text;
      list.appendChild(item);
    });
    list.hidden = errors.length === 0;
  }
  function record(text) {
    errors.push(String(text));
    document.documentElement.setAttribute("data-errors", String(errors.length));
    render();
  }
  document.addEventListener("DOMContentLoaded", render);
  window.reportErrors = errors;
  window.reportError = record;
  window.addEventListener("error", function (e) {
    record("error: " + e.message + " (" + e.filename + ":" + e.lineno + ")");
  });
  window.addEventListener("unhandledrejection", function (e) {
    record("unhandled rejection: " + e.reason);
  });
  document.addEventListener("securitypolicyviolation", function (e) {
    record("refused request: " + e.blockedURI + " (" + e.violatedDirective + ")");
  });
  var consoleError = console.error;
  console.error = function () {
    record("console.error: " + Array.prototype.join.call(arguments, " "));
    consoleError.apply(console, arguments);
  };
})();
