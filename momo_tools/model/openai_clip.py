"""OpenAI's CLIP checkpoint (`ViT-B-32.pt`, what the published MoMo/MDM code loads) as a transformers text tower.

The `.pt` file is a TorchScript archive (or a plain state_dict); only its text tower is used. Its BPE vocabulary,
`bpe_simple_vocab_16e6.txt.gz`, ships with OpenAI's `clip` package and open_clip, not inside the `.pt`: it is looked
for beside the checkpoint, then in those packages.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
import re
import tempfile
from pathlib import Path

import torch

from momo_tools.errors import InputError

VOCAB_FILE = "bpe_simple_vocab_16e6.txt.gz"
MERGES = 49152 - 256 - 2  # OpenAI's tokenizer keeps this many merges of the file


def byte_alphabet() -> list[str]:
    """The 256 printable characters that stand for bytes in byte-level BPE vocabularies (GPT-2, CLIP)."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    extra = [b for b in range(256) if b not in printable]
    return [chr(b) for b in printable] + [chr(256 + n) for n in range(len(extra))]


def find_vocabulary(checkpoint: Path) -> Path:
    candidates = [checkpoint.parent / VOCAB_FILE]
    for package in ("clip", "open_clip"):
        spec = importlib.util.find_spec(package)
        if spec is not None and spec.origin is not None:
            candidates.append(Path(spec.origin).parent / VOCAB_FILE)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise InputError(checkpoint, f"CLIP's BPE vocabulary {VOCAB_FILE} was not found: put it beside the checkpoint")


def tokenizer_from_bpe(vocabulary: Path):
    """A transformers CLIPTokenizer with OpenAI's vocabulary: bytes, bytes + '</w>', the merges, then the specials."""
    import transformers

    lines = gzip.open(vocabulary, "rt", encoding="utf-8").read().split("\n")
    merges = [tuple(line.split()) for line in lines[1 : MERGES + 1] if line.strip()]
    alphabet = byte_alphabet()
    tokens = alphabet + [c + "</w>" for c in alphabet] + ["".join(m) for m in merges]
    tokens += ["<|startoftext|>", "<|endoftext|>"]
    with tempfile.TemporaryDirectory() as folder:
        vocab_path, merges_path = Path(folder) / "vocab.json", Path(folder) / "merges.txt"
        vocab_path.write_text(json.dumps({token: index for index, token in enumerate(tokens)}))
        merges_path.write_text("#version: 0.2\n" + "\n".join(" ".join(m) for m in merges) + "\n")
        return transformers.CLIPTokenizer(str(vocab_path), str(merges_path))


def read_text_tower(checkpoint: Path) -> dict[str, torch.Tensor]:
    """The text tower's weights, read as data: OpenAI's TorchScript archive without running its code (see
    io/torchscript.py), any other checkpoint through `torch.load(weights_only=True)`."""
    from momo_tools.io.torchscript import is_torchscript, read_torchscript_tensors

    if is_torchscript(checkpoint):
        state = read_torchscript_tensors(checkpoint)
    else:
        try:
            state = torch.load(checkpoint, map_location="cpu", weights_only=True)
        except Exception as error:
            raise InputError(checkpoint, f"not an OpenAI CLIP checkpoint ({type(error).__name__}: {error})") from None
    if not isinstance(state, dict) or "token_embedding.weight" not in state or "text_projection" not in state:
        raise InputError(checkpoint, "no CLIP text tower in this file (token_embedding, text_projection)")
    return {key: value.float() for key, value in state.items() if isinstance(value, torch.Tensor)}


def text_model_from_openai(checkpoint: Path):
    """A transformers CLIPTextModelWithProjection holding the text tower of an OpenAI CLIP checkpoint."""
    import transformers

    state = read_text_tower(checkpoint)
    width = state["ln_final.weight"].shape[0]
    layers = 1 + max(int(m.group(1)) for k in state if (m := re.match(r"transformer\.resblocks\.(\d+)\.", k)))
    vocab, positions = state["token_embedding.weight"].shape[0], state["positional_embedding"].shape[0]
    config = transformers.CLIPTextConfig(
        vocab_size=vocab,
        hidden_size=width,
        intermediate_size=state["transformer.resblocks.0.mlp.c_fc.weight"].shape[0],
        num_hidden_layers=layers,
        num_attention_heads=max(width // 64, 1),  # OpenAI CLIP: 64-wide heads
        max_position_embeddings=positions,
        projection_dim=state["text_projection"].shape[1],
        hidden_act="quick_gelu",
        bos_token_id=vocab - 2,
        eos_token_id=vocab - 1,
        pad_token_id=vocab - 1,
    )
    converted = {
        "text_model.embeddings.token_embedding.weight": state["token_embedding.weight"],
        "text_model.embeddings.position_embedding.weight": state["positional_embedding"],
        "text_model.final_layer_norm.weight": state["ln_final.weight"],
        "text_model.final_layer_norm.bias": state["ln_final.bias"],
        "text_projection.weight": state["text_projection"].T.contiguous(),
    }
    for n in range(layers):
        old, new = f"transformer.resblocks.{n}.", f"text_model.encoder.layers.{n}."
        for part, q in zip(("q", "k", "v"), range(3)):
            converted[f"{new}self_attn.{part}_proj.weight"] = state[f"{old}attn.in_proj_weight"][
                q * width : (q + 1) * width
            ]
            converted[f"{new}self_attn.{part}_proj.bias"] = state[f"{old}attn.in_proj_bias"][
                q * width : (q + 1) * width
            ]
        for ours, theirs in (
            ("self_attn.out_proj", "attn.out_proj"),
            ("layer_norm1", "ln_1"),
            ("layer_norm2", "ln_2"),
            ("mlp.fc1", "mlp.c_fc"),
            ("mlp.fc2", "mlp.c_proj"),
        ):
            converted[f"{new}{ours}.weight"] = state[f"{old}{theirs}.weight"]
            converted[f"{new}{ours}.bias"] = state[f"{old}{theirs}.bias"]
    model = transformers.CLIPTextModelWithProjection(config)
    model.load_state_dict(converted)
    return model
