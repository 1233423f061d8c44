// Bundles the dashboard (web/src) with esbuild into OUTDIR:
//   OUTDIR/index.html            references the hashed bundle names
//   OUTDIR/assets/app-HASH.js    (and app-HASH.css): immutable, content-hashed
// With --embed-cpp FILE it also writes a C++ source that holds every file of
// OUTDIR as a byte string with its Content-Type and strong ETag
// (api/dashboard_bundle.hpp), so the fleetmap binary serves the dashboard with
// nothing installed beside it. Called by cmake/WebDashboard.cmake.
//
//   node web/scripts/build.mjs --outdir DIR [--node-modules DIR] [--embed-cpp FILE]
import { createHash } from 'node:crypto';
import { brotliCompressSync, constants as zlibConstants, gzipSync } from 'node:zlib';
import { mkdirSync, readFileSync, readdirSync, rmSync, writeFileSync, renameSync } from 'node:fs';
import { createRequire } from 'node:module';
import { dirname, join, relative, resolve, sep } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const webDir = resolve(dirname(fileURLToPath(import.meta.url)), '..');

function parseArgs(argv) {
  const args = { outdir: null, nodeModules: join(webDir, 'node_modules'), embedCpp: null };
  for (let i = 0; i < argv.length; i += 2) {
    const [flag, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${flag} needs a value`);
    if (flag === '--outdir') args.outdir = resolve(value);
    else if (flag === '--node-modules') args.nodeModules = resolve(value);
    else if (flag === '--embed-cpp') args.embedCpp = resolve(value);
    else throw new Error(`unknown option ${flag}`);
  }
  if (!args.outdir) throw new Error('--outdir is required');
  return args;
}

// Content types by extension; anything else is refused rather than guessed.
const kContentTypes = {
  '.html': 'text/html; charset=utf-8',
  // Not the exact "application/javascript" nor text/*: cpp-httplib compresses
  // those on every response (brotli at quality 11 takes seconds for the
  // bundle); this one it leaves alone, and the embedded variants below are
  // compressed once, here.
  '.js': 'application/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.svg': 'image/svg+xml',
  '.png': 'image/png',
  '.ico': 'image/x-icon',
  '.txt': 'text/plain; charset=utf-8',
};

function contentType(path) {
  const dot = path.lastIndexOf('.');
  const type = dot >= 0 ? kContentTypes[path.slice(dot)] : undefined;
  if (!type) throw new Error(`no content type known for ${path}`);
  return type;
}

async function bundle(args) {
  // esbuild is resolved from the build's node_modules, not from web/.
  const require = createRequire(join(args.nodeModules, 'noop.js'));
  const esbuild = await import(pathToFileURL(require.resolve('esbuild')).href);
  const staging = `${args.outdir}.tmp`;
  rmSync(staging, { recursive: true, force: true });
  const result = await esbuild.build({
    entryPoints: { app: join(webDir, 'src', 'main.js') },
    bundle: true,
    minify: true,
    format: 'esm',
    target: ['es2020', 'chrome100', 'firefox100', 'safari15'],
    entryNames: '[name]-[hash]',
    outdir: join(staging, 'assets'),
    nodePaths: [args.nodeModules],
    metafile: true,
    legalComments: 'eof',
    logLevel: 'warning',
  });
  const find = (ext) => {
    const hit = Object.keys(result.metafile.outputs).find((file) => file.endsWith(ext));
    if (!hit) throw new Error(`esbuild produced no ${ext} output`);
    return relative(staging, resolve(hit)).split(sep).join('/');
  };
  const html = readFileSync(join(webDir, 'index.html'), 'utf8')
    .replace('%APP_JS%', `/${find('.js')}`)
    .replace('%APP_CSS%', `/${find('.css')}`);
  writeFileSync(join(staging, 'index.html'), html);
  // Swap the finished folder in, so a failed build never leaves half a dist.
  rmSync(args.outdir, { recursive: true, force: true });
  renameSync(staging, args.outdir);
}

function listFiles(dir, base = dir) {
  const files = [];
  for (const entry of readdirSync(dir, { withFileTypes: true })) {
    const path = join(dir, entry.name);
    if (entry.isDirectory()) files.push(...listFiles(path, base));
    else files.push('/' + relative(base, path).split(sep).join('/'));
  }
  return files.sort();
}

// A C++ string literal for arbitrary bytes: printable ASCII as is, the rest as
// three-digit octal escapes (octal stops after three digits, so a following
// digit is never swallowed the way a \x escape would swallow it).
function cppLiteral(bytes) {
  const lines = [];
  let line = '';
  for (const b of bytes) {
    if (b === 0x22) line += '\\"';
    else if (b === 0x5c) line += '\\\\';
    else if (b === 0x3f) line += '\\?';  // never form a trigraph
    else if (b >= 0x20 && b < 0x7f) line += String.fromCharCode(b);
    else line += '\\' + b.toString(8).padStart(3, '0');
    if (line.length >= 120) {
      lines.push(`"${line}"`);
      line = '';
    }
  }
  if (line.length > 0 || lines.length === 0) lines.push(`"${line}"`);
  return lines.join('\n    ');
}

function writeEmbedding(args) {
  const files = listFiles(args.outdir);
  const parts = [
    '// Generated by web/scripts/build.mjs from the bundled dashboard (web/). Do not edit.',
    '#include "api/dashboard_bundle.hpp"',
    '',
    'namespace fleetmap::api {',
    'namespace {',
    '',
  ];
  const entries = [];
  files.forEach((path, i) => {
    const bytes = readFileSync(join(args.outdir, path.slice(1)));
    const etag = `"${createHash('sha256').update(bytes).digest('hex')}"`;
    const type = contentType(path);
    parts.push(`// ${path}: ${bytes.length} bytes`);
    parts.push(`constexpr char kFile${i}[] =\n    ${cppLiteral(bytes)};`);
    const view = (name) => `std::string_view(${name}, sizeof(${name}) - 1)`;
    // Pre-compressed variants for the types cpp-httplib would not compress itself.
    let gz = '{}', br = '{}';
    if (bytes.length > 1024 && !type.startsWith('text/')) {
      const gzBytes = gzipSync(bytes, { level: 9 });
      const brBytes = brotliCompressSync(bytes, { params: { [zlibConstants.BROTLI_PARAM_QUALITY]: 11 } });
      parts.push(`constexpr char kFile${i}Gzip[] =\n    ${cppLiteral(gzBytes)};`);
      parts.push(`constexpr char kFile${i}Brotli[] =\n    ${cppLiteral(brBytes)};`);
      gz = view(`kFile${i}Gzip`);
      br = view(`kFile${i}Brotli`);
    }
    entries.push(`    {"${path}", "${type}", ${JSON.stringify(etag)}, ${view(`kFile${i}`)}, ${gz}, ${br}},`);
  });
  parts.push('', `constexpr DashboardAsset kAssets[] = {`, ...entries, '};', '', '}  // namespace', '');
  parts.push(
    'const DashboardBundle& embedded_dashboard() {',
    `  static const DashboardBundle bundle{true, {}, kAssets, ${files.length}};`,
    '  return bundle;',
    '}',
    '',
    '}  // namespace fleetmap::api',
    '',
  );
  const text = parts.join('\n');
  // Rewrite only on change, so an unchanged bundle does not recompile fleetmap_api.
  let old = null;
  try {
    old = readFileSync(args.embedCpp, 'utf8');
  } catch {
    old = null;
  }
  if (old !== text) {
    mkdirSync(dirname(args.embedCpp), { recursive: true });
    writeFileSync(args.embedCpp, text);
  }
}

const args = parseArgs(process.argv.slice(2));
await bundle(args);
if (args.embedCpp) writeEmbedding(args);
console.log(`dashboard bundled into ${args.outdir}${args.embedCpp ? ` and ${args.embedCpp}` : ''}`);
