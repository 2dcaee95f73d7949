"""The backbone, DDIM and MoMo transfer against what the published implementations compute (../shared/reference).

Each case loads the checkpoint through the loader a user's checkpoint goes through and feeds the fixed text features
through the `--text-features` encoder. Comparisons are on valid frames; tolerances are those the README asks for.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from momo_tools.diffusion.motions import frame_mask, generate, invert
from momo_tools.model.attention import MixedAttention
from momo_tools.model.checkpoint import load_model
from momo_tools.model.text_encoders import build_prompt_encoder
from momo_tools.transfer.mixing_window import MixingWindow
from momo_tools.transfer.momo import Member, transfer


class Cases:
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.meta = json.loads((folder / "cases.json").read_text())
        self.arrays = np.load(folder / "cases.npz")
        self.model = load_model(folder / "model000000000.pt")
        self.encoder = build_prompt_encoder(self.model.text_encoder, text_features=folder / "cases.npz")

    def motion(self, key: str) -> torch.Tensor:
        """A published [..., 263, 1, T] array in momo's [..., T, 263] layout."""
        return torch.tensor(self.arrays[key])[..., 0, :].transpose(-1, -2)

    def lengths(self, case: str) -> list[int]:
        return [int(n) for n in self.arrays[f"{case}/lengths"]]


def error(ours: torch.Tensor, reference: torch.Tensor, lengths: list[int]) -> float:
    return max(float((ours[i, :n] - reference[i, :n]).abs().max()) for i, n in enumerate(lengths))


def recorder(store: dict[int, torch.Tensor]):
    def on_step(t: int, *args: torch.Tensor) -> None:
        store[t] = args[-1].clone()

    return on_step


@pytest.fixture(scope="module")
def momo(shared: Path) -> Cases:
    return Cases(shared / "reference" / "momo_tiny")


@pytest.fixture(scope="module")
def mdm(shared: Path) -> Cases:
    return Cases(shared / "reference" / "mdm_enc_tiny")


def test_momo_checkpoint_loads_as_published(momo: Cases) -> None:
    config = momo.model.denoiser.config
    assert (config.arch, config.layers, config.width, config.heads, config.ff_size) == ("decoder", 4, 128, 4, 1024)
    assert (config.leading, config.memory, config.mask_frames) == ("tcond", "cond", True)
    assert (momo.model.schedule.step_count, momo.model.schedule.name) == (100, "cosine")
    assert (momo.model.text_encoder.tokens, momo.model.text_encoder.sentence) == ("distilbert", "clip")


@pytest.mark.parametrize("t", [0, 50, 99])
def test_momo_forward(momo: Cases, t: int) -> None:
    lengths = momo.lengths("forward")
    text = momo.encoder.encode(momo.meta["forward"]["texts"])
    x, mask, steps = momo.motion("forward/x_t"), frame_mask(lengths, 40), torch.full((3,), t)
    with torch.no_grad():
        plain = momo.model.denoiser(x, steps, text, mask)
        uncond = momo.model.denoiser(x, steps, text.unconditional(), mask)
    assert error(plain, momo.motion(f"forward/outputs/plain_t{t}"), lengths) < 1e-4
    assert error(uncond, momo.motion(f"forward/outputs/uncond_t{t}"), lengths) < 1e-4


def test_momo_forward_with_mixed_attention(momo: Cases) -> None:
    spec = momo.meta["forward"]["transfer"]
    lengths = momo.lengths("forward")
    text = momo.encoder.encode(momo.meta["forward"]["texts"])
    mixed = MixedAttention(outs=tuple(spec["out"]), leaders=(spec["leader"],), followers=(tuple(spec["follower"]),))
    processors = [mixed if layer in spec["layers"] else None for layer in range(4)]
    with torch.no_grad():
        out = momo.model.denoiser(
            momo.motion("forward/x_t"), torch.full((3,), 50), text, frame_mask(lengths, 40), processors
        )
    reference = momo.motion("forward/outputs/transfer_t50")
    assert error(out, reference, lengths) < 1e-4
    plain = momo.motion("forward/outputs/plain_t50")
    assert error(out[2:], plain[2:], lengths[2:]) > 1e-2, "mixing must change the output row"


def test_momo_inversion(momo: Cases) -> None:
    case, lengths = momo.meta["invert"], momo.lengths("invert")
    predictions, inputs = {}, {}
    noise = invert(
        momo.model,
        momo.encoder,
        case["texts"],
        momo.motion("invert/x0"),
        lengths,
        on_step=lambda t, x, x0: (predictions.__setitem__(t, x0), inputs.__setitem__(t, x)),
    )
    reference = momo.motion("invert/noise")
    assert error(noise, reference, lengths) / float(reference.abs().max()) < 1e-5
    for row, t in enumerate(case["pred_x0_timesteps"]):
        assert error(predictions[t], momo.motion("invert/pred_x0")[row], lengths) < 1e-3, t
    trajectory = momo.motion("invert/trajectory")
    for row, t in enumerate(case["trajectory_timesteps"]):
        after = noise if t == 99 else inputs[t + 1]
        assert error(after, trajectory[row], lengths) / float(trajectory[row].abs().max()) < 1e-5, t


def test_momo_guided_generation(momo: Cases) -> None:
    case, lengths = momo.meta["generate"], momo.lengths("generate")
    predictions = {}
    sample = generate(
        momo.model,
        momo.encoder,
        case["texts"],
        momo.motion("generate/noise"),
        lengths,
        guidance=case["guidance"],
        on_step=recorder(predictions),
    )
    assert error(sample, momo.motion("generate/sample"), lengths) < 1e-3
    for row, t in enumerate(case["pred_x0_timesteps"]):
        assert error(predictions[t], momo.motion("generate/pred_x0")[row], lengths) < 1e-3, t


@pytest.mark.slow
@pytest.mark.parametrize("name", ["transfer_generated", "transfer_inverted", "transfer_two_followers"])
def test_momo_transfer(momo: Cases, name: str) -> None:
    case, lengths = momo.meta[name], momo.lengths(name)
    spec = case["transfer"]
    members = 1 + len(spec["follower"])
    noise = momo.motion(f"{name}/noise")
    inverted = name == "transfer_inverted"
    leader = Member(case["texts"][0], lengths[0], noise[0], inverted)
    followers = [Member(case["texts"][f], lengths[f], noise[f], inverted) for f in spec["follower"]]
    window = MixingWindow(frozenset(spec["layers"]), frozenset(spec["steps"]))
    assert window == MixingWindow.default(4, 100), "the reference uses the published default window"
    predictions = {}
    result = transfer(
        momo.model, momo.encoder, leader, followers, guidance=2.5, keep_members=True, on_step=recorder(predictions)
    )
    ours = torch.cat([result.members, result.outputs])
    assert result.output_prompts == case["texts"][members:]
    assert error(ours, momo.motion(f"{name}/sample"), lengths) < 1e-3
    for row, t in enumerate(case["pred_x0_timesteps"]):
        assert error(predictions[t], momo.motion(f"{name}/pred_x0")[row], lengths) < 1e-3, t


def test_transfer_without_members_skips_their_late_steps_and_gives_the_same_outputs(momo: Cases) -> None:
    name = "transfer_two_followers"
    case, lengths = momo.meta[name], momo.lengths(name)
    noise = momo.motion(f"{name}/noise")
    leader = Member(case["texts"][0], lengths[0], noise[0])
    followers = [Member(case["texts"][f], lengths[f], noise[f]) for f in (1, 2)]
    rows_per_step = {}  # rows through the network at each timestep: conditional and unconditional (guidance 2.5)
    hook = momo.model.denoiser.register_forward_pre_hook(
        lambda module, args: rows_per_step.__setitem__(int(args[1][0]), args[0].shape[0])
    )
    try:
        result = transfer(momo.model, momo.encoder, leader, followers)
    finally:
        hook.remove()
    assert result.members is None
    assert error(result.outputs, momo.motion(f"{name}/sample")[3:], lengths[3:]) < 1e-3
    assert rows_per_step[10] == 2 * 5 and rows_per_step[9] == 2 * 2 and rows_per_step[0] == 2 * 2


def test_mdm_encoder_checkpoint_loads_as_published(mdm: Cases) -> None:
    config = mdm.model.denoiser.config
    assert (config.arch, config.layers, config.width, config.leading, config.mask_frames) == (
        "encoder",
        2,
        64,
        "tcond",
        False,
    )
    assert mdm.model.schedule.step_count == 1000
    assert (mdm.model.text_encoder.tokens, mdm.model.text_encoder.sentence) == (None, "clip")


@pytest.mark.parametrize("t", [0, 500, 999])
@pytest.mark.parametrize("mask_frames", [False, True])
def test_mdm_encoder_forward(mdm: Cases, t: int, mask_frames: bool) -> None:
    model = load_model(mdm.folder / "model000000000.pt", mask_frames=mask_frames)
    lengths = mdm.lengths("forward")
    text = mdm.encoder.encode(mdm.meta["forward"]["texts"])
    suffix = "maskframes_" if mask_frames else ""
    x, mask, steps = mdm.motion("forward/x_t"), frame_mask(lengths, 40), torch.full((2,), t)
    with torch.no_grad():
        plain = model.denoiser(x, steps, text, mask)
        uncond = model.denoiser(x, steps, text.unconditional(), mask)
    assert error(plain, mdm.motion(f"forward/outputs/plain_{suffix}t{t}"), lengths) < 1e-5
    assert error(uncond, mdm.motion(f"forward/outputs/uncond_{suffix}t{t}"), lengths) < 1e-5


@pytest.mark.slow
def test_mdm_encoder_full_guided_generation(mdm: Cases) -> None:
    case, lengths = mdm.meta["generate"], mdm.lengths("generate")
    steps = {}
    sample = generate(
        mdm.model,
        mdm.encoder,
        case["texts"],
        mdm.motion("generate/noise"),
        lengths,
        guidance=case["guidance"],
        on_step=lambda t, x, x0: steps.__setitem__(t, (x, x0)),
    )
    assert error(sample, mdm.motion("generate/sample"), lengths) < 2e-4
    for row, t in enumerate(case["x_t_timesteps"]):
        assert error(steps[t][0], mdm.motion("generate/x_t")[row], lengths) < 2e-4, t
        assert error(steps[t][1], mdm.motion("generate/pred_x0")[row], lengths) < 2e-4, t


@pytest.mark.slow
def test_mixed_attention_works_in_encoder_layers(mdm: Cases) -> None:
    """MoMo on an original MDM checkpoint: an output mixing attention from a leader and a follower."""
    lengths = [40, 40]
    noise = mdm.motion("generate/noise")
    texts = mdm.meta["generate"]["texts"]
    leader, follower = Member(texts[0], 40, noise[0]), Member(texts[1], 40, noise[1])
    window = MixingWindow.from_ranges(2, 1000, 1, -1, 10, -10)
    result = transfer(mdm.model, mdm.encoder, leader, [follower], window=window, keep_members=True)
    generated = mdm.motion("generate/sample")
    assert error(result.members, generated, lengths) < 2e-4, "the members are plain generations"
    assert torch.isfinite(result.outputs).all()
    assert error(result.outputs, generated[1:], [40]) > 1e-2 and error(result.outputs, generated[:1], [40]) > 1e-2
