// A locked camera: viser's camera controls act on pointer drags (any button, one or two touch
// points), the wheel and WASDQE/arrow keys, so those never reach the page's own listeners. viser
// detects a click on an object as pointerdown + pointerup without movement in between, so
// presses and releases still pass; a press that moved more than CLICK_SLOP_PX is cancelled
// (a synthetic pointercancel, which viser's click detection listens for) before its release
// arrives, so a drag never counts as a click. Listeners run first: window, capture phase, and
// this script precedes viser's. The wheel is not cancelled, so it scrolls the study page. The
// server also puts a drifted camera back (app/viewer/server.py).
(() => {
  const CLICK_SLOP_PX = 6;
  const CAMERA_KEYS = new Set(["KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE",
    "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"]);
  const presses = new Map();
  const swallow = (event) => event.stopImmediatePropagation();
  const on = (type, fn, passive = true) =>
    window.addEventListener(type, fn, {capture: true, passive});
  on("pointerdown", (event) => {
    for (const press of presses.values()) press.moved = true;  // two fingers: a gesture
    presses.set(event.pointerId, {x: event.clientX, y: event.clientY, moved: presses.size > 0});
  });
  on("pointermove", (event) => {
    const press = presses.get(event.pointerId);
    if (press === undefined) return;
    const dx = Math.abs(event.clientX - press.x), dy = Math.abs(event.clientY - press.y);
    if (dx > CLICK_SLOP_PX || dy > CLICK_SLOP_PX) press.moved = true;
    swallow(event);
  });
  on("pointerup", (event) => {
    const press = presses.get(event.pointerId);
    presses.delete(event.pointerId);
    if (press === undefined || !press.moved) return;
    event.target.dispatchEvent(new PointerEvent("pointercancel", {
      bubbles: true, pointerId: event.pointerId, pointerType: event.pointerType}));
  });
  on("pointercancel", (event) => { presses.delete(event.pointerId); });
  on("wheel", swallow);
  on("keydown", (event) => { if (CAMERA_KEYS.has(event.code)) swallow(event); });
  on("keyup", (event) => { if (CAMERA_KEYS.has(event.code)) swallow(event); });
  on("gesturestart", (event) => { event.preventDefault(); swallow(event); }, false);
  window.__viewerCameraLocked = true;
})();
