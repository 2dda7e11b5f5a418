// Builds the player into src/choreocam/render/player/ (or the folder given as the first
// argument): player.js (one minified ES module), the Bullet/MMD wasm it loads beside itself,
// index.html, player.css and NOTICES.txt (the bundled packages' licences). The output depends
// only on package-lock.json and the sources, so CI rebuilds it and compares with the committed copy.
import * as esbuild from "esbuild";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
const out = path.resolve(process.argv[2] || path.join(here, "../../src/choreocam/render/player"));
fs.mkdirSync(out, { recursive: true });

const result = await esbuild.build({
  entryPoints: [path.join(here, "src/main.js")],
  bundle: true,
  format: "esm",
  minify: true,
  legalComments: "none",
  target: ["es2022"],
  outfile: path.join(out, "player.js"),
  metafile: true,
  logLevel: "warning",
  charset: "utf8",
  plugins: [{
    // babylon-mmd's Bezier solver stops early (src/bezier.js says why): ours instead, wherever it is imported
    name: "precise-bezier",
    setup(build) {
      build.onLoad({ filter: /babylon-mmd[\\/]esm[\\/]Runtime[\\/]Animation[\\/]bezierInterpolate\.js$/ }, () => ({
        contents: fs.readFileSync(path.join(here, "src/bezier.js"), "utf8"),
        loader: "js",
      }));
    },
  }],
});

const wasm = path.join(here, "node_modules/babylon-mmd/esm/Runtime/Optimized/wasm/spr/index_bg.wasm");
fs.copyFileSync(wasm, path.join(out, "index_bg.wasm"));
for (const f of ["index.html", "player.css"]) fs.copyFileSync(path.join(here, "static", f), path.join(out, f));

// licences of every package that has a file in the bundle
const packages = new Map();
for (const input of Object.keys(result.metafile.inputs)) {
  const m = input.match(/node_modules\/((?:@[^/]+\/)?[^/]+)\//);
  if (m) packages.set(m[1], true);
}
let notices = "choreocam browser player: third-party packages bundled in player.js and index_bg.wasm\n\n";
for (const name of [...packages.keys()].sort()) {
  const dir = path.join(here, "node_modules", name);
  const pkg = JSON.parse(fs.readFileSync(path.join(dir, "package.json"), "utf8"));
  const licenceFile = fs.readdirSync(dir).find((f) => /^licen[cs]e/i.test(f));
  notices += `${"=".repeat(78)}\n${name} ${pkg.version} — ${pkg.license}\n`;
  notices += `${typeof pkg.repository === "object" ? pkg.repository.url : pkg.repository || pkg.homepage || ""}\n\n`;
  if (licenceFile) notices += fs.readFileSync(path.join(dir, licenceFile), "utf8").trim() + "\n\n";
}
// compiled into the wasm without a licence file of its own in the package
for (const f of fs.readdirSync(path.join(here, "licenses")).sort()) {
  notices += `${"=".repeat(78)}\n` + fs.readFileSync(path.join(here, "licenses", f), "utf8").trim() + "\n\n";
}
fs.writeFileSync(path.join(out, "NOTICES.txt"), notices);

let total = 0;
for (const f of fs.readdirSync(out)) total += fs.statSync(path.join(out, f)).size;
console.log(`player built in ${out}: ${(total / 1e6).toFixed(2)} MB`);
