// Decode stereonav's golden vectors with a non-Python msgpack implementation and compare
// them field by field with their expected JSON (convention: docs/messages.md, "Golden vectors").
//
//   cd tests/vectors && npm install && node check.mjs [DIR]
//
// Exit code 0 if every vector matches, 1 otherwise (one line per vector either way).
// Integers are compared exactly: the decoder returns BigInt for 64-bit msgpack integers
// (useBigInt64) and the expected JSON is parsed with integer literals kept as BigInt.

import { readFileSync, readdirSync } from "node:fs";
import { join, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { decode } from "@msgpack/msgpack";

const dir = process.argv[2] ?? dirname(fileURLToPath(import.meta.url));

// ---------------------------------------------------------------- exact JSON parser
// JSON.parse would round integers above 2^53. This parser returns BigInt for integer
// literals, a JsonFloat for literals with a fraction or exponent, Map for objects, and plain
// values otherwise, so the comparison knows which msgpack type the vector means.
class JsonFloat { constructor(value) { this.value = value; } }

function parseJson(text) {
  let i = 0;
  const fail = (what) => { throw new Error(`JSON: ${what} at offset ${i}`); };
  const ws = () => { while (i < text.length && " \t\r\n".includes(text[i])) i++; };
  function value() {
    ws();
    const c = text[i];
    if (c === "{") {
      i++; const obj = new Map(); ws();
      if (text[i] === "}") { i++; return obj; }
      for (;;) {
        ws(); if (text[i] !== '"') fail("expected a key");
        const k = string(); ws();
        if (text[i++] !== ":") fail("expected ':'");
        obj.set(k, value()); ws();
        if (text[i] === ",") { i++; continue; }
        if (text[i] === "}") { i++; return obj; }
        fail("expected ',' or '}'");
      }
    }
    if (c === "[") {
      i++; const arr = []; ws();
      if (text[i] === "]") { i++; return arr; }
      for (;;) {
        arr.push(value()); ws();
        if (text[i] === ",") { i++; continue; }
        if (text[i] === "]") { i++; return arr; }
        fail("expected ',' or ']'");
      }
    }
    if (c === '"') return string();
    for (const [word, v] of [["true", true], ["false", false], ["null", null]]) {
      if (text.startsWith(word, i)) { i += word.length; return v; }
    }
    const m = /^-?(0|[1-9]\d*)(\.\d+)?([eE][+-]?\d+)?/.exec(text.slice(i));
    if (!m) fail("unexpected character");
    i += m[0].length;
    return (m[2] || m[3]) ? new JsonFloat(Number(m[0])) : BigInt(m[0]);
  }
  function string() {
    const start = i; i++;
    while (text[i] !== '"') { if (text[i] === "\\") i++; i++; if (i >= text.length) fail("open string"); }
    i++;
    return JSON.parse(text.slice(start, i));
  }
  const v = value(); ws();
  if (i !== text.length) fail("trailing characters");
  return v;
}

// ---------------------------------------------------------------- comparison
const isPlainObject = (x) => x !== null && typeof x === "object" && !Array.isArray(x)
  && !(x instanceof Uint8Array);

function compare(expected, actual, path, errors) {
  const here = path || "(root)";
  if (typeof expected === "bigint") {
    if (typeof actual === "bigint" && actual === expected) return;
    if (typeof actual === "number" && Number.isInteger(actual) && BigInt(actual) === expected) return;
    errors.push(`${here}: expected integer ${expected}, got ${typeof actual} ${String(actual)}`);
  } else if (expected instanceof JsonFloat) {
    const want = expected.value;
    if (typeof actual !== "number" || !Object.is(actual, want)) {
      errors.push(`${here}: expected float ${want}, got ${typeof actual} ${String(actual)}`);
    }
  } else if (expected instanceof Map && expected.size === 1 && expected.has("base64")) {
    const want = expected.get("base64");
    if (!(actual instanceof Uint8Array)) {
      errors.push(`${here}: expected bin (base64 ${want}), got ${typeof actual}`);
    } else if (Buffer.from(actual).toString("base64") !== want) {
      errors.push(`${here}: bin differs: expected ${want}, got ${Buffer.from(actual).toString("base64")}`);
    }
  } else if (expected instanceof Map) {
    if (!isPlainObject(actual)) { errors.push(`${here}: expected a map, got ${typeof actual}`); return; }
    const got = Object.keys(actual);
    for (const k of got) if (!expected.has(k)) errors.push(`${here}: unexpected field ${k}`);
    for (const [k, v] of expected) {
      if (!(k in actual)) errors.push(`${here}: missing field ${k}`);
      else compare(v, actual[k], path ? `${path}.${k}` : k, errors);
    }
  } else if (Array.isArray(expected)) {
    if (!Array.isArray(actual) || actual.length !== expected.length) {
      errors.push(`${here}: expected an array of ${expected.length}, got ${String(actual)}`);
      return;
    }
    expected.forEach((v, j) => compare(v, actual[j], `${here}[${j}]`, errors));
  } else if (expected !== actual) {
    errors.push(`${here}: expected ${JSON.stringify(expected)}, got ${String(actual)}`);
  }
}

// ---------------------------------------------------------------- main
const names = readdirSync(dir).filter((f) => f.endsWith(".msgpack")).sort();
let failed = 0;
if (names.length === 0) { console.error(`no *.msgpack vectors in ${dir}`); process.exit(1); }
for (const name of names) {
  const base = name.slice(0, -".msgpack".length);
  const errors = [];
  try {
    const doc = parseJson(readFileSync(join(dir, `${base}.json`), "utf8"));
    const bytes = readFileSync(join(dir, name));
    const decoded = decode(bytes, { useBigInt64: true });
    if (!(doc instanceof Map) || !doc.has("message")) throw new Error("no 'message' in the JSON");
    compare(doc.get("message"), decoded, "", errors);
    // the documented header of every stereonav message
    const kind = doc.get("kind");
    const schema = { pair: "Pair", disparity: "Disparity", direction: "Direction", cmd_vel: "CmdVel",
                     scan: "Scan", odom: "Odometry" }[kind];
    if (!schema) errors.push(`unknown kind ${kind}`);
    const enc = doc.get("zenoh_encoding");
    if (doc.get("accept") === true && enc !== `application/msgpack;stereonav.${schema}.v1`) {
      errors.push(`zenoh_encoding ${enc} does not match kind ${kind}`);
    }
    if (doc.get("accept") === true && decoded.v !== 1) errors.push(`v is ${decoded.v}, expected 1`);
    if (doc.get("key") !== `stereonav/${decoded.robot}/${kind}`) errors.push(`key ${doc.get("key")} does not match`);
  } catch (exc) {
    errors.push(String(exc && exc.message ? exc.message : exc));
  }
  if (errors.length) {
    failed++;
    console.log(`FAIL ${base}`);
    for (const e of errors) console.log(`     ${e}`);
  } else {
    console.log(`ok   ${base}`);
  }
}
console.log(`${names.length - failed}/${names.length} vectors match`);
process.exit(failed ? 1 : 0);
