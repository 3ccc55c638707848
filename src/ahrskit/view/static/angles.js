// The numbers the page shows for a quaternion: roll, pitch, yaw (ZYX Euler, ENU) and compass
// heading (0° = north, clockwise), degrees. The same formulas as ahrskit.quaternion.to_euler
// and ahrskit/view/frames.py display_angles_deg; the browser test checks the page against it.
const DEG = 180 / Math.PI;

// writes [roll, pitch, yaw, heading] of q = [w, x, y, z] (at offset k of a flat array) to out
export function anglesDeg(q, out, k = 0) {
  const w = q[k], x = q[k + 1], y = q[k + 2], z = q[k + 3];
  out[0] = Math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)) * DEG;
  out[1] = Math.asin(Math.min(1, Math.max(-1, 2 * (w * y - z * x)))) * DEG;
  out[2] = Math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) * DEG;
  out[3] = (((90 - out[2]) % 360) + 360) % 360;
  return out;
}
