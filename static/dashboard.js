// Live refresh of dashboard pages: re-fetch this page and swap its #live part every few
// seconds (no full reload: scroll position and open details stay). Paused while hidden. A page
// whose fresh #live has no data-refresh-s (a finished job) stops refreshing.
const live = document.getElementById("live");
if (live && live.dataset.refreshS) {
  const seconds = Number(live.dataset.refreshS);
  let timer = null;
  const refresh = async () => {
    if (document.hidden) return;
    try {
      const response = await fetch(location.href, {headers: {"Accept": "text/html"}, credentials: "same-origin"});
      if (!response.ok || response.redirected) return;
      const page = new DOMParser().parseFromString(await response.text(), "text/html");
      const fresh = page.getElementById("live");
      if (fresh) {
        live.replaceChildren(...fresh.childNodes);
        if (!fresh.dataset.refreshS) clearInterval(timer);
      }
    } catch (error) {
      // Offline for a moment: the next tick tries again.
    }
  };
  timer = setInterval(refresh, seconds * 1000);
}
// Copy buttons: <button data-copy="#id"> copies the text of that element.
for (const button of document.querySelectorAll("button[data-copy]")) {
  button.addEventListener("click", async () => {
    const source = document.querySelector(button.dataset.copy);
    if (!source) return;
    await navigator.clipboard.writeText(source.value ?? source.textContent);
    button.textContent = "Copied";
  });
}
