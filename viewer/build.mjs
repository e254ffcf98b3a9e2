// Builds dist/: the page (index.html, viewer.css, copied) and viewer.js (src/main.js with
// three.js, bundled and minified by esbuild). The output depends only on the sources and the
// versions in package-lock.json, so CI can check that a rebuild gives the committed dist/
// byte for byte; `cargo build` embeds dist/ and never needs Node.
import { build } from 'esbuild';
import { copyFileSync, mkdirSync } from 'node:fs';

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
copyFileSync('index.html', 'dist/index.html');
copyFileSync('viewer.css', 'dist/viewer.css');
