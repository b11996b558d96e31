// A Foxglove user script of the ift-ros layout: the measured FRF's |P| and |S| = |1 / (1 + C P)| of the controller
// in force on it (eq. 4), in dB over frequency, with the campaign's bound S_b (a constant bound; a bound given as a
// curve is not drawn). It reads the FRF, the controller's realisation (its second-order sections, rows
// [b0 b1 b2 a0 a1 a2] in z^-1, at ts_s) and the campaign's settings, so it works live and on a bag.
type Numbers = ArrayLike<number>;
type Frf = { f_hz: Numbers; re: Numbers; im: Numbers };
type Realisation = { ts_s: number; sos: Numbers; version: number | bigint };
type Campaign = { settings_yaml: string };
type Output = {
  f_hz: number[];
  plant_db: number[];
  s_db: number[];
  sb_db: number[];
  controller_version: number;
};

export const inputs = ["/orchestrator/frf", "/controller/realisation", "/tuner/campaign"];
export const output = "/foxglove_script/ift_ros/sensitivity";

let frf: Frf | undefined;
let realisation: Realisation | undefined;
let sbDb = Number.NaN;

// C(exp(j 2 pi f ts)) of the sections, as [re, im]
function controllerResponse(sos: Numbers, tsS: number, fHz: number): [number, number] {
  const w = 2 * Math.PI * fHz * tsS;
  const z1: [number, number] = [Math.cos(w), -Math.sin(w)]; // z^-1
  const z2: [number, number] = [Math.cos(2 * w), -Math.sin(2 * w)]; // z^-2
  let re = 1;
  let im = 0;
  for (let i = 0; i + 5 < sos.length; i += 6) {
    const nr = sos[i]! + sos[i + 1]! * z1[0] + sos[i + 2]! * z2[0];
    const ni = sos[i + 1]! * z1[1] + sos[i + 2]! * z2[1];
    const dr = sos[i + 3]! + sos[i + 4]! * z1[0] + sos[i + 5]! * z2[0];
    const di = sos[i + 4]! * z1[1] + sos[i + 5]! * z2[1];
    const d = dr * dr + di * di;
    const qr = (nr * dr + ni * di) / d;
    const qi = (ni * dr - nr * di) / d;
    [re, im] = [re * qr - im * qi, re * qi + im * qr];
  }
  return [re, im];
}

export default function script(event: { topic: string; message: unknown }): Output | undefined {
  if (event.topic === inputs[0]) {
    frf = event.message as Frf;
  } else if (event.topic === inputs[1]) {
    realisation = event.message as Realisation;
  } else {
    const m = /bound:\s*\n\s*sb_db:\s*([-+0-9.eE]+)\s*$/m.exec((event.message as Campaign).settings_yaml);
    sbDb = m ? Number(m[1]) : Number.NaN;
  }
  if (frf === undefined || realisation === undefined) {
    return undefined;
  }
  const out: Output = {
    f_hz: [],
    plant_db: [],
    s_db: [],
    sb_db: [],
    controller_version: Number(realisation.version),
  };
  for (let k = 0; k < frf.f_hz.length; k++) {
    const f = frf.f_hz[k]!;
    const [pr, pi] = [frf.re[k]!, frf.im[k]!];
    const [cr, ci] = controllerResponse(realisation.sos, realisation.ts_s, f);
    const lr = 1 + (cr * pr - ci * pi);
    const li = cr * pi + ci * pr;
    out.f_hz.push(f);
    out.plant_db.push(10 * Math.log10(pr * pr + pi * pi));
    out.s_db.push(-10 * Math.log10(lr * lr + li * li));
    out.sb_db.push(sbDb);
  }
  return out;
}
