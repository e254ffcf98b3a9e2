// Builds dist/viewer.js: src/main.js with three.js, bundled and minified by esbuild (the page,
// index.html and viewer.css, is served as written). The output depends only on the sources and the
// versions in package-lock.json, so CI can check that a rebuild gives the committed dist/
// byte for byte; `cargo build` embeds dist/ and never needs Node.
import { build } from 'esbuild';
import { mkdirSync } from 'node:fs';

mkdirSync('dist', { recursive: true });
await build({
  entryPoints: ['src/main.js'],
  bundle: true,
  minify: true,
  format: 'esm',
  target: 'es2022',
  legalComments: 'eof',
  charset: 'utf8',
  outfile: 'dist/viewer.js',
  logLevel: 'warning',
});
