// The 3D view's page (viser's client) inside the participant's page, loaded before viser's.
//
// viser's client only retries a dropped websocket while document.hasFocus() is true, which is
// false inside an iframe while the participant works in the parent page: make it always true.
Document.prototype.hasFocus = function () { return true; };

// Tells the page that holds the view (the participant's page) what it cannot see from outside
// the frame: "drawn" once an animation frame drew the scene (at least data-triangles triangles:
// the table and its objects, not only the floor grid), and "click" when the participant clicks
// in the view (not a drag), so the page can answer at once. Messages go to this origin only.
// It also gives viser's root element the main landmark (accessibility).
(() => {
  const SCENE_TRIANGLES = Number(document.currentScript.dataset.triangles);
  const tell = (what) => {
    if (window.parent === window) return;
    try { window.parent.postMessage({studyViewer: what}, location.origin); } catch (e) {}
  };
  let drawn = false, triangles = 0, counting = false;
  const frameDone = () => {
    counting = false;
    if (!drawn && triangles >= SCENE_TRIANGLES) { drawn = true; tell("drawn"); }
    triangles = 0;
  };
  const count = (n) => {
    if (drawn) return;
    triangles += n;
    if (!counting) { counting = true; requestAnimationFrame(frameDone); }
  };
  for (const proto of [window.WebGL2RenderingContext, window.WebGLRenderingContext]) {
    if (!proto) continue;
    for (const [name, at] of [["drawElements", 1], ["drawArrays", 2],
                              ["drawElementsInstanced", 1], ["drawArraysInstanced", 2]]) {
      const original = proto.prototype[name];
      if (!original) continue;
      proto.prototype[name] = function (mode, ...rest) {
        if (mode === 4) count(Math.floor(rest[at - 1] / 3));  // TRIANGLES
        return original.call(this, mode, ...rest);
      };
    }
  }
  const SLOP_PX = 6;
  let down = null;
  window.addEventListener("pointerdown", (e) => { down = {x: e.clientX, y: e.clientY}; },
    {capture: true, passive: true});
  window.addEventListener("pointerup", (e) => {
    if (down && Math.abs(e.clientX - down.x) <= SLOP_PX && Math.abs(e.clientY - down.y) <= SLOP_PX)
      tell("click");
    down = null;
  }, {capture: true, passive: true});
  document.addEventListener("DOMContentLoaded", () => {
    const root = document.getElementById("root");
    if (root) { root.setAttribute("role", "main"); root.setAttribute("aria-label", "3D view"); }
  });
})();
