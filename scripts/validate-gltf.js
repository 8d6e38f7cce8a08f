// Validates a glTF file with the Khronos validator (npm gltf-validator, installed by
// scripts/install-node-tools into out/tools): prints the issues, exits 1 on any error.
//   node scripts/validate-gltf.js FILE.glb
const fs = require('fs'), path = require('path');
const validator = require(process.env.RIGLESS_GLTF_VALIDATOR || path.join(__dirname, '..', 'out', 'tools', 'node_modules', 'gltf-validator'));
const file = process.argv[2];
const asset = new Uint8Array(fs.readFileSync(file));
validator.validateBytes(asset, {uri: file, maxIssues: 100,
  externalResourceFunction: (uri) => new Promise((res, rej) => {
    try { res(new Uint8Array(fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(uri))))); } catch (e) { rej(e.toString()); }
  })}).then((r) => { console.log(JSON.stringify(r.issues, null, 1)); process.exit(r.issues.numErrors > 0 ? 1 : 0); })
  .catch((e) => { console.error(e); process.exit(2); });
