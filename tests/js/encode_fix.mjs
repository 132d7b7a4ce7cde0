// Encode RelativeFix messages with @msgpack/msgpack's default options and write them to
// stdout, each as a 4-byte big-endian length followed by its bytes. With those defaults
// integral doubles (0.0, 2.0) are written as msgpack integers.
// Usage: node encode_fix.mjs COUNT T0_S DT_S X_M Y_M Z_M
import { encode } from "@msgpack/msgpack";

const [count, t0, dt, x, y, z] = process.argv.slice(2).map(Number);
for (let seq = 0; seq < count; seq++) {
  const fix = {
    v: 1, type: "fix", src: "jscam1", seq: seq, t: t0 + seq * dt, kind: "camera",
    target: "uav1", p_n: [x, y, z], cov_n: [0.04, 0, 0, 0, 0.04, 0, 0, 0, 0.09],
    rel_g: [x, y, z], obs_p_n: [0, 0, 0], n_rays: 0, n_scans: 1, quality: 1,
  };
  const bytes = Buffer.from(encode(fix));
  const len = Buffer.alloc(4);
  len.writeUInt32BE(bytes.length);
  process.stdout.write(len);
  process.stdout.write(bytes);
}
