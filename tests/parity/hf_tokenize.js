// Hugging Face's tokenizers (npm `tokenizers`, the Rust library's native binding) over a corpus:
//   node hf_tokenize.js TOKENIZER.json CORPUS OUT
// CORPUS: records of u32 little-endian length + bytes. OUT: one line per record, "ok ID ID ..."
// or "err invalid-utf8" when the bytes are not UTF-8 (a JavaScript string, like Rust's &str, can
// only hold valid text: the strict decoder refuses what the binding could never be given).
const fs = require('fs');
const { Tokenizer } = require('tokenizers');

async function main() {
  const [tokenizerPath, corpusPath, outPath] = process.argv.slice(2);
  const tokenizer = Tokenizer.fromFile(tokenizerPath);
  const corpus = fs.readFileSync(corpusPath);
  const decoder = new TextDecoder('utf-8', { fatal: true, ignoreBOM: true });
  const lines = [];
  for (let at = 0; at + 4 <= corpus.length;) {
    const n = corpus.readUInt32LE(at);
    at += 4;
    const bytes = corpus.subarray(at, at + n);
    at += n;
    let text;
    try {
      text = decoder.decode(bytes);
    } catch (e) {
      lines.push('err invalid-utf8');
      continue;
    }
    const enc = await tokenizer.encode(text, null, { addSpecialTokens: false });
    const ids = enc.getIds();
    lines.push(ids.length ? 'ok ' + ids.join(' ') : 'ok');
  }
  fs.writeFileSync(outPath, lines.join('\n') + '\n');
}

main().catch((e) => { console.error(e); process.exit(1); });
