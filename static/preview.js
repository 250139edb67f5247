// Dashboard preview and replay pages: play a section without reloading the page (which would
// reconnect the 3D view). Without this script the forms still post and come back to the page.
(() => {
  "use strict";
  const status = document.querySelector(".play-status");
  const say = (text) => { if (status) status.textContent = text; };
  for (const form of document.querySelectorAll("form.play-section")) {
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      const section = form.querySelector("input[name=section]").value;
      try {
        const response = await fetch(form.action, {
          method: "POST",
          body: new FormData(form),
          headers: {Accept: "application/json"},
          credentials: "same-origin",
        });
        if (response.status === 202) {
          say(`Playing section ${section}.`);
        } else {
          const body = await response.json().catch(() => ({}));
          say(body.detail || "The section could not be played; reload the page (sign in again?).");
        }
      } catch (error) {
        say("The server could not be reached.");
      }
    });
  }
})();
