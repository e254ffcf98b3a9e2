// Builds vendor/three.js: the parts of three.js the viewer uses (every `THREE.Name` and every name
// imported from '../vendor/three.js' in src/), bundled and minified by esbuild into one ES module.
// The viewer's own modules in src/ are served as written; only this third-party bundle is built.
// The output depends only on src/ and the versions in package-lock.json, so CI can check that a
// rebuild gives the committed vendor/ byte for byte; `cargo build` embeds it and never needs Node.
import { build } from 'esbuild';
import { mkdirSync, readdirSync, readFileSync } from 'node:fs';

/** Where three.js's add-ons live, by the names the viewer imports. */
const ADDONS = {
  GLTFLoader: 'three/examples/jsm/loaders/GLTFLoader.js',
  OrbitControls: 'three/examples/jsm/controls/OrbitControls.js',
};

const names = new Set();
for (const file of readdirSync('src').filter((f) => f.endsWith('.js')).sort()) {
  const source = readFileSync(`src/${file}`, 'utf8');
  for (const [, name] of source.matchAll(/\bTHREE\.([A-Za-z_$][\w$]*)/g)) names.add(name);
  for (const [, list] of source.matchAll(/import\s*\{([^}]*)\}\s*from\s*'\.\.\/vendor\/three\.js'/g)) {
    for (const name of list.split(',').map((n) => n.trim()).filter(Boolean)) names.add(name);
  }
}
const core = [...names].filter((n) => !(n in ADDONS)).sort();
const addons = [...names].filter((n) => n in ADDONS).sort();
const entry = [
  `export { ${core.join(', ')} } from 'three';`,
  ...addons.map((n) => `export { ${n} } from '${ADDONS[n]}';`),
].join('\n');

mkdirSync('vendor', { recursive: true });
await build({
  stdin: { contents: entry, resolveDir: '.', sourcefile: 'three-entry.js', loader: 'js' },
  bundle: true,
  minify: true,
  format: 'esm',
  target: 'es2022',
  legalComments: 'eof',
  charset: 'utf8',
  outfile: 'vendor/three.js',
  logLevel: 'warning',
});
