// WebGL renderers that draw on the CPU (Chromium's SwiftShader, Mesa's llvmpipe and softpipe,
// Windows' Basic Render Driver): there a multisampled frame of the robot costs about three times
// an unsampled one (0.28 s and 0.09 s in headless Chromium), so viser's three.js renderer is
// asked for a context without multisampling: always (data-mode "never") or, with "auto", where
// a probe context's renderer name (unmasked where the browser allows) says so; the answer is
// left on window.__viewerSoftwareGL.
(() => {
  const mode = document.currentScript.dataset.mode; // "auto" or "never"
  const SOFTWARE = /swiftshader|llvmpipe|softpipe|software|basic render/i;
  const getContext = HTMLCanvasElement.prototype.getContext;
  let software = null;
  const isSoftware = () => {
    if (software !== null) return software;
    software = false;
    try {
      const gl = getContext.call(document.createElement("canvas"), "webgl");
      if (gl) {
        const info = gl.getExtension("WEBGL_debug_renderer_info");
        const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
        software = SOFTWARE.test(name);
        const lose = gl.getExtension("WEBGL_lose_context");
        if (lose) lose.loseContext();
      }
    } catch (error) { software = false; }
    window.__viewerSoftwareGL = software;
    return software;
  };
  HTMLCanvasElement.prototype.getContext = function (kind, options, ...rest) {
    if (/^(webgl2?|experimental-webgl)$/.test(kind) && (mode === "never" || isSoftware())) {
      options = Object.assign({}, options, {antialias: false});
    }
    return getContext.call(this, kind, options, ...rest);
  };
})();
