// MMD's key-frame curve, solved to double precision. It replaces babylon-mmd's BezierInterpolate in the bundle
// (build.mjs): that one stops its bisection after 15 steps or within 1e-5 in x, so at the first frame of a
// steep curve (a cut's second key, say) the camera can sit a fraction of a unit off the key's values.
//
// The curve runs from (0, 0) to (1, 1) with control points (x1, y1), (x2, y2) in 0..1; x(t) is monotonic, so
// Newton's method, kept inside a bisection bracket, finds the t with x(t) = x.

/**
 * @param {number} x1
 * @param {number} x2
 * @param {number} y1
 * @param {number} y2
 * @param {number} x weight in 0..1
 * @returns {number} the curve's y at x
 */
export function BezierInterpolate(x1, x2, y1, y2, x) {
  if (x <= 0) return 0;
  if (x >= 1) return 1;
  const bx = (t) => { const s = 1 - t; return 3 * s * s * t * x1 + 3 * s * t * t * x2 + t * t * t; };
  const dbx = (t) => { const s = 1 - t; return 3 * s * s * x1 + 6 * s * t * (x2 - x1) + 3 * t * t * (1 - x2); };
  let lo = 0, hi = 1, t = x;
  for (let i = 0; i < 60; i++) {
    const f = bx(t) - x;
    if (Math.abs(f) < 1e-14) break;
    if (f < 0) lo = t; else hi = t;
    const d = dbx(t);
    let next = d > 1e-12 ? t - f / d : 0.5 * (lo + hi);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (hi - lo < 1e-15) break;
    t = next;
  }
  const s = 1 - t;
  return 3 * s * s * t * y1 + 3 * s * t * t * y2 + t * t * t;
}
