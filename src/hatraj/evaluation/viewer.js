// hatraj viewer: poses the robot meshes from per-frame joint transforms (run by plotly.py's
// post_script once the figure is drawn). Data: the JSON in #hatraj-data (see viewer.py).
(function () {
  const D = JSON.parse(document.getElementById("hatraj-data").textContent);
  const gd = document.getElementById("hatraj-plot");
  const menu = document.getElementById("hatraj-method");
  const slider = document.getElementById("hatraj-t");
  const play = document.getElementById("hatraj-play");
  const clock = document.getElementById("hatraj-time");
  const V = D.robot.vertices, B = D.robot.body, nV = B.length;
  let m = 0, t = 0, timer = null;

  function apply(T, b, x, y, z) {  // T: [7][12] rows of [R | p], joint frame b
    const a = T[b];
    return [a[0] * x + a[1] * y + a[2] * z + a[3],
            a[4] * x + a[5] * y + a[6] * z + a[7],
            a[8] * x + a[9] * y + a[10] * z + a[11]];
  }

  function pose() {
    const M = D.methods[m], T = M.transforms[t];
    const xs = new Array(nV), ys = new Array(nV), zs = new Array(nV);
    for (let v = 0; v < nV; v++) {
      const w = apply(T, B[v], V[3 * v], V[3 * v + 1], V[3 * v + 2]);
      xs[v] = w[0]; ys[v] = w[1]; zs[v] = w[2];
    }
    const cx = [], cy = [], cz = [], C = D.capsules;
    for (let c = 0; c < C.joint.length; c++) {
      const p = apply(T, C.joint[c], ...C.p1[c]), q = apply(T, C.joint[c], ...C.p2[c]);
      cx.push(p[0], q[0], null); cy.push(p[1], q[1], null); cz.push(p[2], q[2], null);
    }
    const ee = M.ee[t], R = D.traces.robot;
    Plotly.restyle(gd, {x: [xs, xs, cx, [ee[0]]], y: [ys, ys, cy, [ee[1]]],
                        z: [zs, zs, cz, [ee[2]]]},
                   [R[0], R[1], D.traces.capsules, D.traces.ee]);
    if (D.human) poseHuman(t * D.dt);
    clock.textContent = "t = " + (t * D.dt).toFixed(2) + " s (" + (t + 1) + "/" +
      M.transforms.length + ")";
    slider.value = t;
    document.body.dataset.frame = t;
  }

  function poseHuman(time) {  // keyframe meshes interpolated linearly at time (s)
    const H = D.human, n = H.t.length;
    let i = 0;
    while (i < n - 1 && H.t[i + 1] <= time) i++;
    const j = Math.min(i + 1, n - 1);
    const w = (j === i || time <= H.t[i]) ? 0 : Math.min(1, (time - H.t[i]) / (H.t[j] - H.t[i]));
    const xs = [], ys = [], zs = [];
    for (let c = 0; c < H.traces.length; c++) {
      const a = H.vertices[i][c], b = H.vertices[j][c];
      const x = [], y = [], z = [];
      for (let v = 0; v < a.length; v++) {
        x.push(a[v][0] + w * (b[v][0] - a[v][0]));
        y.push(a[v][1] + w * (b[v][1] - a[v][1]));
        z.push(a[v][2] + w * (b[v][2] - a[v][2]));
      }
      xs.push(x); ys.push(y); zs.push(z);
    }
    Plotly.restyle(gd, {x: xs, y: ys, z: zs}, H.traces);
  }

  function stop() {
    if (timer !== null) { clearInterval(timer); timer = null; }
    play.textContent = "play";
  }

  function setMethod(i) {
    stop();
    m = i; t = Math.min(t, D.methods[m].transforms.length - 1);
    menu.value = i;
    const vis = D.traces.paths.map((_, j) => j === i);
    Plotly.restyle(gd, {visible: vis}, D.traces.paths);
    slider.max = D.methods[m].transforms.length - 1;
    document.body.dataset.frames = D.methods[m].transforms.length;
    pose();
  }

  menu.addEventListener("change", () => setMethod(parseInt(menu.value, 10)));
  slider.addEventListener("input", () => { stop(); t = parseInt(slider.value, 10); pose(); });
  play.addEventListener("click", () => {
    if (timer !== null) { stop(); return; }
    if (t >= D.methods[m].transforms.length - 1) t = 0;
    play.textContent = "pause";
    timer = setInterval(() => {  // real time: one waypoint per dt
      if (t >= D.methods[m].transforms.length - 1) { stop(); return; }
      t += 1; pose();
    }, 1000 * D.dt);
  });

  const h = new URLSearchParams(window.location.hash.slice(1));
  const start = Math.max(0, Math.min(parseInt(h.get("method") || "0", 10) || 0,
                                     D.methods.length - 1));
  t = Math.max(0, parseInt(h.get("t") || "0", 10) || 0);
  setMethod(start);
  document.body.dataset.methods = D.methods.length;
  document.body.dataset.ready = "1";
})();
