"""stnet.model: shapes, parameter counts (the reference architecture's, and a layer-by-layer count for
every preset and switch), gradients, determinism, the visual observation and its geometry, losses and
labels, checkpoints."""

from __future__ import annotations

import json
import math
import os

import pytest
import torch
from torch.nn.functional import interpolate

from stnet.model import (
    CheckpointError,
    GCFNet,
    STNet,
    STNetConfig,
    gcf_pseudo_label,
    get_preset,
    load_checkpoint,
    load_weights,
    qam_label,
    read_checkpoint,
    save_checkpoint,
    stnet_loss,
)
from stnet.model.fusion import sine_position_encoding
from stnet.model.visual import ALEXNET, _resize_map, alexnet


def count(module: torch.nn.Module | None) -> int:
    return 0 if module is None else sum(p.numel() for p in module.parameters())


def inputs(model: STNet, batch: int, seed: int = 0, dtype: torch.dtype = torch.uint8):
    """Random template, crop (0..255) and raw GCF maps (about the reference's -0.01..0.5 range)."""
    g = torch.Generator().manual_seed(seed)
    c = model.config
    template = torch.randint(0, 256, (batch, 3, c.template_size, c.template_size), generator=g).to(dtype)
    crop = torch.randint(0, 256, (batch, 3, c.crop_size, c.crop_size), generator=g).to(dtype)
    gcf = torch.rand(batch, c.gcf_maps, c.gcf_size, c.gcf_size, generator=g, dtype=torch.float64) * 0.51 - 0.01
    return template, crop, gcf


@pytest.fixture(scope="module")
def paper() -> STNet:
    torch.manual_seed(0)
    return STNet("paper")


@pytest.fixture(scope="module")
def lite() -> STNet:
    torch.manual_seed(0)
    return STNet("lite")


# ---------------------------------------------------------------- parameter counts (§4.6)


def test_paper_parameter_counts(paper: STNet) -> None:
    assert count(paper) == 10_174_720
    assert count(paper.visual) == 2_336_320
    assert count(paper.audio.backbone) == 3_516_736
    assert count(paper.audio.head) == 65_792
    assert count(paper.fusion.mha) == 262_656
    assert count(paper.position_head) == 131_584
    assert count(paper.quality.mlp) == 98_432
    f = paper.fusion
    for norm in (f.norm1_visual, f.norm1_audio, f.norm_visual, f.norm_audio, f.norm_fused, paper.quality.norm):
        assert count(norm) == 627_200
    assert paper.feature_size == 35 and paper.visual.scale_cells == (22, 35, 47)


def test_reference_preset() -> None:
    model = STNet("reference")
    assert model.config.theta_v is None
    assert count(model) == 10_174_720
    assert model.feature_size == 35 and model.visual.scale_cells == (22, 35, 53)
    assert model.state_dict().keys() == STNet("paper").state_dict().keys()


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"layernorm": "token"}, 6_414_592),
        ({"share_mha": False}, 10_174_720 + 262_656),
        ({"ln_after_sum": False}, 10_174_720 - 627_200),
        ({"audio_head": "none"}, 10_174_720 - 65_792),
        ({"pe_in": "qk"}, 10_174_720),
    ],
)
def test_switch_parameter_counts(change: dict, expected: int) -> None:
    assert count(STNet(get_preset("paper").replace(**change))) == expected


def test_gcfnet_parameter_counts() -> None:
    config = get_preset("paper")
    assert count(GCFNet(config)) == 3_647_808  # GCFnet.py: 3 bias-free layers
    fc = GCFNet(config.replace(gcf_head="fc"))
    assert count(fc) == 3_582_528  # the released GCFnet_pre.pth
    stnet_audio = STNet("paper").audio
    stnet_audio.backbone.load_state_dict(fc.backbone.state_dict())  # the transfer to STNet
    stnet_audio.head.load_state_dict(fc.head.state_dict())


def layer_by_layer_count(c: STNetConfig) -> tuple[int, int]:
    """(parameters, feature side n) of an STNet as its layers are described (docs/model.md), counted by
    hand: AlexNetV1 convs with biases, BatchNorm (2 per channel) after conv1..conv4 (visual) or conv1..conv5
    (audio), the audio conv6 of the template's feature side; bias-free attention and heads."""
    def cells(side: int) -> int:  # AlexNetV1: receptive field 87 px, total stride 8
        return (side - 87) // 8 + 1

    convs = ((11, 1), (5, 2), (3, 1), (3, 2), (3, 2))  # (kernel, groups) of conv1..conv5

    def alexnet_count(audio: bool) -> int:
        total, c_in = 0, 3  # RGB, or the m2 = 3 vgGCF maps
        for i, ((k, groups), c_out) in enumerate(zip(convs, c.channels), start=1):
            total += k * k * (c_in // groups) * c_out + c_out + (2 * c_out if i < 5 or audio else 0)
            c_in = c_out
        k6 = cells(c.template_size)
        return total + (k6 * k6 * (c_in // 2) * c_in + c_in if audio else 0)

    d, n = c.width, cells(c.audio_size) - cells(c.template_size) + 1
    norm = 2 * (d * n * n if c.layernorm == "whole" else d)  # weight and bias per normalised element
    mha = 4 * d * d + 2 * d  # w_q, w_k, w_v, w_o and a LayerNorm(d)
    norms = 5 + c.ln_after_sum  # LN1 visual and audio, LN_v, LN_a, the QAM's (+ LN_av)
    head = 2 * d * d + 2 * d if c.position_head == "regress" else d * d + d + 2 * n * n  # + learnt cell centres
    total = (alexnet_count(False) + alexnet_count(True) + (d * d + d if c.audio_head == "fc" else 0)
             + mha * (1 if c.share_mha else 2) + norm * norms + head + d * d + d * (d // 2) + d // 2)
    return total, n


@pytest.mark.parametrize("name", ["paper", "reference", "lite"])
@pytest.mark.parametrize("change", [{}, {"layernorm": "token"}, {"share_mha": False}, {"ln_after_sum": False},
                                    {"audio_head": "none"}, {"position_head": "regress"},
                                    {"position_head": "softargmax"}])
def test_parameter_count_layer_by_layer(name: str, change: dict) -> None:
    config = get_preset(name).replace(**change)
    model = STNet(config)
    assert (count(model), model.feature_size) == layer_by_layer_count(config)


def test_lite_preset_sizes(lite: STNet) -> None:
    assert lite.config.layernorm == "token" and lite.config.position_head == "softargmax"
    assert (count(lite), lite.feature_size) == layer_by_layer_count(lite.config)
    assert lite.feature_size == 10  # 176 px audio input: 12 cells, minus the 3-cell conv6, plus 1


# ---------------------------------------------------------------- shapes and inputs


@pytest.mark.parametrize("preset", ["lite", "paper", "reference"])
def test_output_shapes_batch_one(preset: str, paper: STNet, lite: STNet) -> None:
    model = {"lite": lite, "paper": paper}.get(preset) or STNet(preset)
    template, crop, gcf = inputs(model, 1)
    with model.inference():
        out = model(template, crop, gcf)
    n = model.feature_size
    assert out.position.shape == (1, 2) and out.quality.shape == (1,)
    assert out.position.dtype == torch.float32
    assert ((out.quality > 0) & (out.quality < 1)).all()
    obs = out.observation
    assert obs.score_map.shape == (1, n, n)
    assert obs.center.shape == (1, 2) and obs.size.shape == obs.score.shape == obs.found.shape == (1,)


def test_lite_batch_and_training_mode_batch_one(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 3)
    with lite.inference():
        assert lite(template, crop, gcf).position.shape == (3, 2)
    lite.train()
    out = lite(template[:1], crop[:1], gcf[:1])  # no squeeze at batch size 1 (docs/decisions.md, B14)
    assert out.position.shape == (1, 2) and out.quality.shape == (1,)


def test_cached_template_and_input_dtypes_agree(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 2)
    with lite.inference():
        direct = lite(template, crop, gcf)
        cached = lite(lite.embed_template(template), crop, gcf)
        floats = lite(template.float(), crop.float(), gcf.float())
    torch.testing.assert_close(direct.position, cached.position, rtol=0, atol=0)
    torch.testing.assert_close(direct.position, floats.position)
    torch.testing.assert_close(direct.quality, floats.quality)


def test_input_validation(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 2)
    with pytest.raises(ValueError, match="crop: expected RGB images of shape"):
        lite(template, crop[:, :, :100], gcf)
    with pytest.raises(ValueError, match="template"):
        lite(crop, crop, gcf)
    with pytest.raises(ValueError, match=r"gcf: expected shape \(B, 3, 40, 40\)"):
        lite(template, crop, gcf[:, :2])
    with pytest.raises(ValueError, match="batch sizes differ"):
        lite(template, crop[:1], gcf)


def test_gcf_maps_are_normalised_and_resized_inside(lite: STNet) -> None:
    _, _, gcf = inputs(lite, 1)
    seen = []
    hook = lite.audio.backbone.net.conv1.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    with lite.inference():
        lite.audio(gcf)
    hook.remove()
    size = lite.config.audio_size
    expected = interpolate(((gcf + 0.01) / 0.51).float(), size=(size, size), mode="nearest-exact")
    torch.testing.assert_close(seen[0], expected)


def test_config_validation_and_json_round_trip() -> None:
    config = get_preset("lite")
    for name in ("lite", "paper", "reference"):
        assert type(config).from_dict(json.loads(json.dumps(get_preset(name).to_dict()))) == get_preset(name)
    with pytest.raises(ValueError, match="layernorm"):
        config.replace(layernorm="batch")
    with pytest.raises(ValueError, match="unknown fields"):
        type(config).from_dict({**config.to_dict(), "bogus": 1})
    with pytest.raises(ValueError, match="unknown STNet preset 'tiny'"):
        get_preset("tiny")
    with pytest.raises(ValueError, match="search_sizes"):
        STNet(config.replace(search_sizes=(100, 176)))


def test_configurations_written_before_a_field_existed_load_as_they_were() -> None:
    stored = get_preset("lite").to_dict()
    del stored["position_head"]  # checkpoints before the soft-argmax head
    config = type(get_preset("lite")).from_dict(stored)
    assert config.position_head == "regress"
    assert type(STNet(config).position_head).__name__ == "PositionHead"


def test_soft_argmax_head_is_an_expectation_over_the_token_cells(lite: STNet) -> None:
    head = lite.position_head
    n = lite.feature_size
    cells = head.cells.detach()
    assert cells.shape == (n * n, 2)
    # initial cells: a row-major grid of the visual map's cell centres, increasing in u along a row
    assert (cells[1:n, 0] > cells[: n - 1, 0]).all() and torch.equal(cells[:n, 1], cells[0, 1].expand(n))
    torch.testing.assert_close(cells[n, 1] - cells[0, 1], cells[1, 0] - cells[0, 0])
    tokens = torch.randn(4, n * n, lite.config.width, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        weights = head.score(tokens).squeeze(-1).softmax(-1)
        torch.testing.assert_close(head(tokens), weights @ cells)
        lo, hi = cells.min(0).values, cells.max(0).values
        out = head(tokens)
        assert ((out >= lo) & (out <= hi)).all()  # a convex combination of the cells


# ---------------------------------------------------------------- gradients, determinism


VARIANTS = {
    "lite": {},
    "paper-switches": {"layernorm": "whole"},  # every switch as in paper and reference, at lite sizes
    "separate-mha": {"share_mha": False},
    "pe-qk": {"pe_in": "qk"},
    "no-ln-after-sum": {"ln_after_sum": False},
    "no-audio-head": {"audio_head": "none"},
    "regression-head": {"position_head": "regress"},
}


def assert_every_parameter_learns(model: STNet, batch: int) -> None:
    template, crop, gcf = inputs(model, batch)
    model.train()
    out = model(template, crop, gcf)
    target = torch.full((batch, 2), 60.0)
    stnet_loss(out.position, out.quality, target).total.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_parameter_gets_a_gradient(variant: str) -> None:
    torch.manual_seed(1)
    assert_every_parameter_learns(STNet(get_preset("lite").replace(**VARIANTS[variant])), batch=2)


def test_gcfnet_trains_on_the_pseudo_label() -> None:
    torch.manual_seed(2)
    net = GCFNet(get_preset("lite"))
    _, _, gcf = inputs(STNet("lite"), 2)
    activation = net(gcf)
    n = net.backbone.cells
    assert activation.shape == (2, n, n)
    label = gcf_pseudo_label(torch.tensor([[60.0, 60.0], [50.0, 70.0]]), torch.tensor([[30.0, 36.0]] * 2),
                             net.backbone.cell_centers())
    assert label.shape == (2, n, n) and label.sum() > 0
    torch.nn.functional.mse_loss(activation, label).backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_every_paper_parameter_gets_a_gradient(paper: STNet) -> None:
    assert_every_parameter_learns(paper, batch=1)
    paper.zero_grad(set_to_none=True)


def test_variants_change_the_output(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 1)
    outputs = []
    for change in ({}, {"pe_in": "qk"}):
        torch.manual_seed(0)
        model = STNet(get_preset("lite").replace(**change))
        with model.inference():
            outputs.append(model(template, crop, gcf).position)
    assert not torch.equal(*outputs)


def test_inference_is_deterministic_and_restores_the_mode(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 2)
    lite.train()
    with lite.inference():
        assert not lite.training and torch.is_inference_mode_enabled()
        a, b = lite(template, crop, gcf), lite(template, crop, gcf)
    assert lite.training
    torch.testing.assert_close(a.position, b.position, rtol=0, atol=0)
    torch.testing.assert_close(a.quality, b.quality, rtol=0, atol=0)
    torch.testing.assert_close(a.observation.score_map, b.observation.score_map, rtol=0, atol=0)


# ---------------------------------------------------------------- visual observation and geometry


def test_observation_threshold(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 2)
    for theta, found in ((math.inf, False), (-math.inf, True), (None, True)):
        model = STNet(lite.config.replace(theta_v=theta))
        model.load_state_dict(lite.state_dict())
        with model.inference():
            obs = model(template, crop, gcf).observation
        assert obs.found.tolist() == [found, found]
        if not found:
            assert obs.at(0) is None and obs.at(1) is None
        else:
            o = obs.at(1)
            assert o is not None and o.score == pytest.approx(float(obs.score_map[1].max()))
            assert min(abs(o.size - s) for s in model.visual.box_sizes().tolist()) < 1e-4


def test_observation_maps_the_peak_to_crop_pixels(lite: STNet) -> None:
    template, crop, gcf = inputs(lite, 1)
    with lite.inference():
        obs = lite(template, crop, gcf).observation
    n = lite.feature_size
    iy, ix = divmod(int(obs.score_map[0].argmax()), n)
    a, b = lite.visual.cell_to_crop()[int(obs.scale[0])].tolist()
    assert obs.center[0].tolist() == pytest.approx([a * ix + b, a * iy + b])


def test_cell_to_crop_of_the_paper_scales(paper: STNet) -> None:
    # 400 px scale: correlation cell i at search pixel 8 i + 63, 120 / 400 crop pixels per search pixel
    a, b = paper.visual.cell_to_crop()[1].tolist()
    assert (a, b) == pytest.approx((2.4, (63 + 0.5) * 0.3 - 0.5))
    assert paper.visual.box_sizes().tolist() == pytest.approx([127 * 120 / s for s in (300, 400, 500)])


def test_audio_cell_centres_of_the_paper(paper: STNet) -> None:
    centres = paper.audio.backbone.cell_centers()
    i = torch.arange(35, dtype=torch.float64)
    grid = (8 * i + 63 + 0.5) * 40 / 400 - 0.5  # audio pixel 8 i + 63 -> GCF grid index
    torch.testing.assert_close(centres, grid * 120 / 39)


@pytest.mark.parametrize(("n_in", "n_out"), [(120, 300), (120, 402), (22, 35), (53, 35), (40, 176)])
def test_resize_maps_match_interpolate(n_in: int, n_out: int) -> None:
    a, b = _resize_map(n_out, n_in)
    p = torch.arange(n_out, dtype=torch.float64)
    ramp = torch.arange(n_in, dtype=torch.float64).expand(1, 1, 1, n_in)
    bilinear = interpolate(ramp, size=(1, n_out), mode="bilinear", align_corners=False)[0, 0, 0]
    inside = (a * p + b >= 0) & (a * p + b <= n_in - 1)  # bilinear clamps at the borders
    torch.testing.assert_close(bilinear[inside], (a * p + b)[inside])
    nearest = interpolate(ramp, size=(1, n_out), mode="nearest-exact")[0, 0, 0]
    assert ((nearest - (a * p + b)).abs() <= 0.5 + 1e-9).all()


def test_alexnet_geometry_is_its_receptive_field() -> None:
    """Output cell i depends on input columns 8 i .. 8 i + 86 exactly, so its centre is 8 i + 43."""
    net = alexnet(get_preset("lite")).eval()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.Conv2d):
                m.weight.abs_()
                m.bias.zero_()
    size = 120
    cells = ALEXNET.cells(size)
    with torch.no_grad():
        base = net(torch.zeros(1, 3, 87, size))
    assert base.shape[-2:] == (1, cells)
    support = torch.zeros(cells, size, dtype=torch.bool)
    with torch.no_grad():
        for u in range(size):
            x = torch.zeros(1, 3, 87, size)
            x[..., u] = 1000.0
            support[:, u] = (net(x) - base).abs().amax(dim=(0, 1, 2)) > 0
    for i in range(cells):
        cols = support[i].nonzero().flatten()
        assert (cols.min().item(), cols.max().item()) == (8 * i, 8 * i + 86)
        assert (cols.min().item() + cols.max().item()) / 2 == ALEXNET.stride * i + ALEXNET.offset


def test_sine_position_encoding() -> None:
    pe = sine_position_encoding(5, 16)  # (25, 16): channels 0..7 encode y, 8..15 encode x
    y, x, j = 3, 1, 2
    token = pe[y * 5 + x]
    freq = 1e4 ** (2 * (j // 2) / 8)
    assert token[j].item() == pytest.approx(math.sin((y + 1) / freq), abs=1e-6)
    assert token[j + 1].item() == pytest.approx(math.cos((y + 1) / freq), abs=1e-6)
    assert token[8 + j].item() == pytest.approx(math.sin((x + 1) / freq), abs=1e-6)


# ---------------------------------------------------------------- losses and labels (§5)


def test_qam_label_values() -> None:
    errors = torch.tensor([0.0, 1.0, 10.0, 30.73, 50.0])
    position = torch.stack([errors, torch.zeros(5)], -1)
    label = qam_label(position, torch.zeros(5, 2))
    torch.testing.assert_close(label, torch.tensor([1.0, 0.975, 0.755, 0.354, 0.152]), atol=6e-4, rtol=0)


def test_stnet_loss_detaches_the_label() -> None:
    position = torch.tensor([[10.0, 20.0], [50.0, 60.0]], requires_grad=True)
    quality = torch.tensor([0.5, 0.9], requires_grad=True)
    target = torch.tensor([[12.0, 20.0], [50.0, 70.0]])
    loss = stnet_loss(position, quality, target)
    loss.quality.backward()
    assert position.grad is None and quality.grad is not None
    assert loss.position.item() == pytest.approx((4 + 0 + 0 + 100) / 4)
    label = 2 / (torch.exp(0.05 * torch.tensor([2.0, 10.0])) + 1)
    assert loss.total.item() == pytest.approx(loss.position.item() + ((quality - label) ** 2).mean().item())


def test_gcf_pseudo_label() -> None:
    cells = torch.arange(0.0, 120.0, 1.0)
    center = torch.tensor([[60.0, 40.0]])
    size = torch.tensor([[40.0, 20.0]])  # a wide face: sigma_x = 16, sigma_y = 8
    label = gcf_pseudo_label(center, size, cells)
    assert label.shape == (1, 120, 120) and set(label.unique().tolist()) == {0.0, 1.0}
    semi = math.sqrt(2 * math.log(2))  # N = 0.5 at sqrt(2 ln 2) sigma
    row = label[0, 40]
    cols = cells[row > 0]
    assert cols.min() == math.ceil(60 - semi * 16) and cols.max() == math.floor(60 + semi * 16)
    rows = cells[label[0, :, 60] > 0]
    assert rows.min() == math.ceil(40 - semi * 8) and rows.max() == math.floor(40 + semi * 8)
    assert gcf_pseudo_label(center, size, cells, lam=0.99).sum() < label.sum()


# ---------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip(lite: STNet, tmp_path) -> None:
    template, crop, gcf = inputs(lite, 2)
    lite.train()
    lite(template, crop, gcf)  # move the BatchNorm statistics off their initial values
    path = save_checkpoint(lite, tmp_path / "lite.safetensors", metadata={"epoch": 7})
    assert os.listdir(tmp_path) == ["lite.safetensors"]
    header, _ = read_checkpoint(path)
    assert header["preset"] == "lite" and header["metadata"] == {"epoch": 7}
    loaded = load_checkpoint(path, preset="lite")
    assert not loaded.training and loaded.config == lite.config
    for k, v in lite.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k
    with lite.inference(), loaded.inference():
        torch.testing.assert_close(lite(template, crop, gcf).position, loaded(template, crop, gcf).position,
                                   rtol=0, atol=0)
    fresh = STNet("lite")
    load_weights(fresh, path)
    assert torch.equal(fresh.quality.mlp[0].weight, lite.quality.mlp[0].weight)


def test_gcfnet_checkpoint_round_trip(tmp_path) -> None:
    net = GCFNet(get_preset("lite"))
    loaded = load_checkpoint(save_checkpoint(net, tmp_path / "gcf.safetensors"))
    assert isinstance(loaded, GCFNet)
    with pytest.raises(CheckpointError, match="holds a GCFNet, the model is a STNet"):
        load_weights(STNet("lite"), tmp_path / "gcf.safetensors")


def test_checkpoint_wrong_preset(lite: STNet, tmp_path) -> None:
    path = save_checkpoint(lite, tmp_path / "lite.safetensors")
    with pytest.raises(CheckpointError, match=r"lite\.safetensors: holds preset 'lite', expected 'paper'"):
        load_checkpoint(path, preset="paper")
    with pytest.raises(CheckpointError, match=r"the model is preset 'reference'.*channels"):
        load_weights(STNet("reference"), path)
    with pytest.raises(CheckpointError, match=r"does not fit the model \(shapes differ: audio\.backbone"):
        load_checkpoint(path, overrides={"channels": (16, 32, 48, 48, 32)})
    with pytest.raises(CheckpointError, match="bad configuration"):
        load_checkpoint(path, overrides={"colour": "red"})
    # per-token LayerNorms and the regression head: the weights fit any map size
    regress = save_checkpoint(STNet(lite.config.replace(position_head="regress")), tmp_path / "regress.safetensors")
    overridden = load_checkpoint(regress, overrides={"audio_size": 200})
    assert overridden.feature_size != lite.feature_size
    # the soft-argmax head learns one coordinate per token: its checkpoints keep their map size
    with pytest.raises(CheckpointError, match=r"shapes differ: position_head\.cells \(100, 2\) in the file"):
        load_checkpoint(path, overrides={"audio_size": 200})


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "foreign"])
def test_checkpoint_corrupted(lite: STNet, tmp_path, damage: str) -> None:
    path = save_checkpoint(lite, tmp_path / "lite.safetensors")
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data[-100] ^= 0xFF
    elif damage == "garbage":
        data = bytearray(b"\x80\x04not a checkpoint" * 10)
    if damage == "foreign":  # a valid safetensors file without our header
        from safetensors.torch import save_file

        save_file({"w": torch.zeros(3)}, str(path))
    else:
        path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"lite\.safetensors: "):
        load_checkpoint(path)


def test_observe_then_fuse_equals_forward():
    model = STNet("lite")
    crop = torch.rand(2, 3, 120, 120, generator=torch.Generator().manual_seed(0)) * 255
    gcf = torch.rand(2, 3, 40, 40, generator=torch.Generator().manual_seed(1)) * 0.3
    with model.inference():
        z = model.embed_template(torch.rand(2, 3, model.config.template_size, model.config.template_size) * 255)
        full = model(z, crop, gcf)
        visual, observation = model.observe(z, crop)
        position, quality = model.fuse(visual, gcf)
    torch.testing.assert_close(position, full.position, rtol=0, atol=0)
    torch.testing.assert_close(quality, full.quality, rtol=0, atol=0)
    torch.testing.assert_close(observation.center, full.observation.center, rtol=0, atol=0)
