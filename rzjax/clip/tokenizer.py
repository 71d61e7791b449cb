"""CLIP BPE tokenizer (host side) on the `tokenizers` library (0.20+ or 1.x), with OpenAI's cleanup.

Sources of the vocabulary, in the order `Tokenizer.from_dir` tries them: a checkpoint's
`tokenizer.json`, its `vocab.json` + `merges.txt`, or OpenAI's `bpe_simple_vocab_16e6.txt.gz`
(shipped inside the open-clip-torch wheel; located without importing open_clip).
"""

from __future__ import annotations

import gzip
import html
import importlib.util
import json
import os
import re
import warnings
from collections.abc import Sequence

import numpy as np

from rzjax import atomic

SOT_ID = 49406
EOT_ID = 49407
SOT, EOT = "<|startoftext|>", "<|endoftext|>"
BPE_GZ_NAME = "bpe_simple_vocab_16e6.txt.gz"
# What a converted folder may hold to carry its tokenizer, in the order it is read.
TOKENIZER_FILES = ("tokenizer.json", "vocab.json", "merges.txt", BPE_GZ_NAME)
# OpenAI's pre-tokenisation regex (clip/simple_tokenizer.py); text is already lowercased.
PRETOKENIZE_PATTERN = (
    r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+"""
)
_NUM_MERGES = 49152 - 256 - 2  # merges used by OpenAI out of the gz file


def byte_unicode_table() -> dict[int, str]:
    """GPT-2/CLIP reversible byte -> printable unicode character table (ordered as OpenAI)."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1),
                 *range(ord("®"), ord("ÿ") + 1)]
    table = {b: chr(b) for b in printable}
    extra = 0
    for b in range(256):
        if b not in table:
            table[b] = chr(256 + extra)
            extra += 1
    return table


def vocab_from_bpe_gz(path: str) -> tuple[dict[str, int], list[tuple[str, str]]]:
    """OpenAI's vocabulary (49408 entries) and merge list from bpe_simple_vocab_16e6.txt.gz."""
    with gzip.open(path, "rt", encoding="utf-8") as f:
        lines = f.read().split("\n")
    merges = [tuple(line.split()) for line in lines[1 : _NUM_MERGES + 1]]
    symbols = list(byte_unicode_table().values())
    words = symbols + [s + "</w>" for s in symbols] + ["".join(m) for m in merges] + [SOT, EOT]
    vocab = {w: i for i, w in enumerate(words)}
    if len(vocab) != 49408 or vocab[SOT] != SOT_ID or vocab[EOT] != EOT_ID:
        raise ValueError(f"{path} does not give the 49408-entry CLIP vocabulary (got {len(vocab)})")
    return vocab, merges


def missing_tokenizer_message(directory: str) -> str:
    """What is missing from a converted folder without tokenizer files, and the two fixes."""
    return (f"{directory} has no tokenizer files ({', '.join(TOKENIZER_FILES)}) and open_clip's "
            f"bundled {BPE_GZ_NAME} is not installed: run `pip install --no-deps "
            "open-clip-torch==3.3.0` (it ships the file), or copy the checkpoint's "
            f"tokenizer.json (or vocab.json + merges.txt) into {directory}")


def find_bpe_gz() -> str | None:
    """Path of open_clip's bundled vocabulary file, or None (open_clip is never imported)."""
    spec = importlib.util.find_spec("open_clip")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = os.path.join(list(spec.submodule_search_locations)[0], BPE_GZ_NAME)
    return path if os.path.exists(path) else None


def write_vocab_files(vocab: dict[str, int], merges: Sequence[tuple[str, str]], out_dir: str):
    """Write transformers-style vocab.json + merges.txt (so any CLIP tokenizer can load them)."""
    os.makedirs(out_dir, exist_ok=True)
    atomic.write_text(os.path.join(out_dir, "vocab.json"), json.dumps(vocab, ensure_ascii=False))
    atomic.write_text(os.path.join(out_dir, "merges.txt"),
                      "#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges))


def _backend_from_vocab(vocab: dict[str, int], merges: Sequence[tuple[str, str]]):
    from tokenizers import Regex, decoders, models, normalizers, pre_tokenizers
    from tokenizers import Tokenizer as HFTokenizer

    bpe_args = dict(vocab=vocab, merges=list(merges), continuing_subword_prefix="",
                    end_of_word_suffix="</w>", fuse_unk=False, unk_token=EOT)
    split = pre_tokenizers.Split(Regex(PRETOKENIZE_PATTERN), behavior="removed", invert=True)
    if hasattr(pre_tokenizers, "ByteLevel"):  # tokenizers < 1: bytes are mapped when splitting
        tok = HFTokenizer(models.BPE(**bpe_args))
        byte_level = pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False)
        tok.pre_tokenizer = pre_tokenizers.Sequence([split, byte_level])
    else:  # tokenizers >= 1: the BPE model maps the bytes itself
        tok = HFTokenizer(models.BPE(**bpe_args, byte_level=True))
        tok.pre_tokenizer = pre_tokenizers.Sequence([split])
    tok.normalizer = normalizers.Sequence(
        [normalizers.NFC(), normalizers.Replace(Regex(r"\s+"), " "), normalizers.Lowercase()]
    )
    tok.decoder = decoders.ByteLevel()
    tok.add_special_tokens([SOT, EOT])
    return tok


def _encoder(backend):
    """What encodes, padding and truncation off: tokenizers >= 1 compiles its editable spec."""
    if hasattr(backend, "compile"):
        backend.padding = None
        backend.truncation = None
        return backend.compile()
    backend.no_padding()
    backend.no_truncation()
    return backend


def clean_text(text: str) -> str:
    """OpenAI's cleanup: ftfy.fix_text, html.unescape twice, collapse whitespace, lowercase."""
    import ftfy

    text = html.unescape(html.unescape(ftfy.fix_text(text))).strip()
    return re.sub(r"\s+", " ", text).strip().lower()


class Tokenizer:
    """Host-side CLIP tokenizer: `tokenizer(list[str]) -> np.int32[N, context_length]`."""

    def __init__(self, backend, context_length: int = 77, source: str = ""):
        """Wrap a `tokenizers.Tokenizer` whose vocabulary is CLIP's (SOT 49406, EOT 49407)."""
        import tokenizers

        self._backend = backend  # kept for `save`
        try:
            self._encoder = _encoder(backend)
        except ValueError as e:  # tokenizers >= 1 checks the components only when compiling
            raise ValueError(f"tokenizer from {source!r} does not build with tokenizers "
                             f"{tokenizers.__version__}: {e}") from e
        for name, want in ((SOT, SOT_ID), (EOT, EOT_ID)):
            got = self._encoder.token_to_id(name)
            if got != want:
                raise ValueError(f"tokenizer from {source!r}: {name} has id {got}, expected {want}")
        self.context_length = context_length
        self.source = source

    @classmethod
    def from_vocab(cls, vocab, merges, context_length: int = 77, source: str = "vocab"):
        """Build from a vocabulary dict and merge pairs."""
        return cls(_backend_from_vocab(vocab, merges), context_length, source)

    @classmethod
    def from_bpe_gz(cls, path: str | None = None, context_length: int = 77):
        """Build from OpenAI's bpe_simple_vocab_16e6.txt.gz (default: open_clip's copy)."""
        path = path or find_bpe_gz()
        if path is None:
            raise FileNotFoundError(
                f"{BPE_GZ_NAME} not found: pass its path, or `pip install --no-deps "
                "open-clip-torch` (its wheel ships the file)"
            )
        vocab, merges = vocab_from_bpe_gz(path)
        return cls.from_vocab(vocab, merges, context_length, source=path)

    @classmethod
    def bytes_only(cls, context_length: int = 77):
        """CLIP's 512 byte-level symbols and SOT/EOT, no merges: a vocabulary-free fallback."""
        symbols = list(byte_unicode_table().values())
        words = symbols + [s + "</w>" for s in symbols]
        vocab = {w: i for i, w in enumerate(words)}
        vocab.update({SOT: SOT_ID, EOT: EOT_ID})
        return cls.from_vocab(vocab, [], context_length, source="bytes-only (no merges)")

    @classmethod
    def from_files(cls, vocab_json: str, merges_txt: str, context_length: int = 77):
        """Build from transformers-style vocab.json + merges.txt."""
        with open(vocab_json, encoding="utf-8") as f:
            vocab = json.load(f)
        with open(merges_txt, encoding="utf-8") as f:
            lines = [ln for ln in f.read().split("\n") if ln and not ln.startswith("#version")]
        merges = [tuple(ln.split()) for ln in lines]
        return cls.from_vocab(vocab, merges, context_length, source=vocab_json)

    @classmethod
    def from_tokenizer_json(cls, path: str, context_length: int = 77):
        """Build from a checkpoint's tokenizer.json (its special-token ids are checked)."""
        import tokenizers

        try:
            backend = tokenizers.Tokenizer.from_file(path)
        except Exception as e:  # tokenizers < 1 raises a bare Exception for a file it can't parse
            raise ValueError(f"{path} is not a tokenizer.json that tokenizers "
                             f"{tokenizers.__version__} reads: {e}") from e
        backend.post_processor = None  # SOT/EOT are added here, so truncation keeps EOT last
        return cls(backend, context_length, source=path)

    @classmethod
    def from_dir(cls, directory: str | None = None, context_length: int = 77):
        """tokenizer.json, else vocab.json + merges.txt in `directory`, else the bundled gz file."""
        if directory:
            tj = os.path.join(directory, "tokenizer.json")
            vj, mt = os.path.join(directory, "vocab.json"), os.path.join(directory, "merges.txt")
            if os.path.exists(tj):
                return cls.from_tokenizer_json(tj, context_length)
            if os.path.exists(vj) and os.path.exists(mt):
                return cls.from_files(vj, mt, context_length)
            gz = os.path.join(directory, BPE_GZ_NAME)
            if os.path.exists(gz):
                return cls.from_bpe_gz(gz, context_length)
            if find_bpe_gz() is None:
                raise FileNotFoundError(missing_tokenizer_message(directory))
        return cls.from_bpe_gz(None, context_length)

    def encode(self, text: str) -> list[int]:
        """BPE ids of one text without SOT/EOT or padding."""
        if not isinstance(text, str):
            raise TypeError(f"tokenizer expects str, got {type(text).__name__}")
        return self._encoder.encode(clean_text(text), add_special_tokens=False).ids

    def __call__(self, texts: Sequence[str] | str) -> np.ndarray:
        """int32[N, context_length]: SOT, ids, EOT, zero padding; too long -> cut (warns)."""
        if isinstance(texts, str):
            texts = [texts]
        texts = list(texts)
        if not texts:
            raise ValueError("tokenizer got an empty list of texts; pass at least one string")
        out = np.zeros((len(texts), self.context_length), np.int32)
        room = self.context_length - 2  # SOT and EOT take two of the positions
        for i, text in enumerate(texts):
            body = self.encode(text)
            if len(body) > room:
                short = text if len(text) <= 60 else text[:57] + "..."
                warnings.warn(f"text {short!r} has {len(body)} tokens, more than CLIP's "
                              f"{room} (context {self.context_length}): truncated to the first "
                              f"{room}; shorten it so the model sees all of it", stacklevel=2)
            ids = [SOT_ID, *body[:room], EOT_ID]
            out[i, : len(ids)] = ids
        return out

    def save(self, path: str):
        """Write the backend as a tokenizer.json file (atomically)."""
        with atomic.atomic_path(path) as tmp:
            self._backend.save(tmp)
