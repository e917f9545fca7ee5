"""The LaneAF PyTorch datasets: sample format, augmentation, determinism, raw frames vs cache."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lanebench.affinity import affinity_fields  # noqa: E402
from lanebench.baselines.laneaf.data import (  # noqa: E402
    IMAGENET_MEAN,
    IMAGENET_STD,
    Augmentation,
    AugmentParams,
    CacheDataset,
    FrameDataset,
    augment_arrays,
    normalize_image,
    sample_rng,
)
from lanebench.cache import load_image  # noqa: E402
from lanebench.geometry import get_geometry  # noqa: E402
from lanebench.targets import laneaf_sample  # noqa: E402

CULANE = get_geometry("laneaf-culane")
SMALL = dataclasses.replace(CULANE, name="culane-quarter", input_scale=0.25)  # 416x144 input, 104x36 output


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """A tiny synthetic CULane set (8 train frames) and its frames."""
    from lanebench.converters import get_converter
    from lanebench.index import IndexHeader, write_index
    from lanebench.synth import generate

    root = tmp_path_factory.mktemp("synth_culane")
    generate("culane", root, frames=None, seed=5, splits={"train": 8})
    conv = get_converter("culane")
    frames = list(conv.read_dataset(root, split="train"))
    index = root / "train.jsonl"
    write_index(index, IndexHeader("culane", "train", conv.VERSION, str(root)), frames)
    return root, frames, index


def _lane_frame(synth):
    root, frames, _ = synth
    i = next(k for k, f in enumerate(frames) if sum(len(lane) > 1 for lane in f.lanes) >= 2)
    return root, frames, i


# ------------------------------------------------------------------------------------------------ sample format
def test_frame_sample_is_the_original_val_path(synth):
    root, frames, i = _lane_frame(synth)
    ds = FrameDataset(frames, root, CULANE)
    s = ds[i]
    ref = laneaf_sample(frames[i], load_image(root, frames[i]), CULANE)
    assert {k: tuple(v.shape) for k, v in s.items()} == {
        "image": (3, 288, 832), "mask": (1, 72, 208), "vaf": (2, 72, 208), "haf": (1, 72, 208),
        "instance": (72, 208), "index": ()}
    assert s["image"].dtype == torch.float32 and s["instance"].dtype == torch.uint8 and int(s["index"]) == i
    want = (ref["image"].astype(np.float32) / 255 - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
    np.testing.assert_allclose(s["image"].numpy(), want.transpose(2, 0, 1), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(s["instance"].numpy(), ref["instance"])
    np.testing.assert_array_equal(s["mask"][0].numpy(), (ref["instance"] > 0).astype(np.float32))
    np.testing.assert_array_equal(s["haf"][0].numpy(), ref["haf"])
    np.testing.assert_array_equal(s["vaf"].numpy(), ref["vaf"].transpose(2, 0, 1))
    assert ds.image_path(i) == frames[i].image_path


def test_normalize_image_is_imagenet_on_rgb():
    img = np.zeros((2, 3, 3), np.uint8)
    img[..., 0] = 255
    out = normalize_image(img)
    assert out.shape == (3, 2, 3)
    np.testing.assert_allclose(out[:, 0, 0], [(1 - 0.485) / 0.229, -0.456 / 0.224, -0.406 / 0.225], rtol=1e-6)


# ------------------------------------------------------------------------------------------------ augmentation
def test_identity_parameters_reproduce_cached_arrays(synth):
    root, frames, i = _lane_frame(synth)
    ref = laneaf_sample(frames[i], load_image(root, frames[i]), CULANE)
    img, inst = augment_arrays(ref["image"], ref["instance"], AugmentParams.identity(CULANE), CULANE, source="cache")
    np.testing.assert_array_equal(inst, ref["instance"])
    np.testing.assert_allclose(img * 255, ref["image"].astype(np.float32), atol=1e-3)


def test_identity_from_the_original_image_is_close_to_the_nearest_chain(synth):
    # one warp from the full-resolution label approximates the original's crop/resize/x0.5/x0.25 nearest chain
    from lanebench.masks import label_image

    root, frames, i = _lane_frame(synth)
    f = frames[i]
    bgr = load_image(root, f)
    ref = laneaf_sample(f, bgr, CULANE)
    img, inst = augment_arrays(bgr[..., ::-1], label_image(f, CULANE), AugmentParams.identity(CULANE), CULANE,
                               source="original")
    fg = (inst > 0) | (ref["instance"] > 0)
    assert (inst[fg] == ref["instance"][fg]).mean() > 0.9
    assert np.abs(img * 255 - ref["image"]).mean() < 1.0


def test_flip_mirrors_image_and_labels_without_swapping_ids(synth):
    root, frames, i = _lane_frame(synth)
    ref = laneaf_sample(frames[i], load_image(root, frames[i]), CULANE)
    p = dataclasses.replace(AugmentParams.identity(CULANE), flip=True)
    img, inst = augment_arrays(ref["image"], ref["instance"], p, CULANE, source="cache")
    # GroupRandomHorizontalFlip keeps the ids.  Output pixel j holds input pixel 4j (the original's x0.25 nearest
    # pick), whose mirror 831 - 4j lies nearest to the stored input pixel 832 - 4j = output 208 - j: the mirrored
    # grid moved one column right, and column 0 (208 is outside the grid) is ignored.
    mirrored = ref["instance"][:, ::-1]
    np.testing.assert_array_equal(inst[:, 1:], mirrored[:, :-1])
    assert (inst[:, 0] == 255).all()
    np.testing.assert_allclose(img * 255, ref["image"][:, ::-1].astype(np.float32), atol=1e-3)


def test_crop_shifts_by_whole_output_pixels(synth):
    root, frames, i = _lane_frame(synth)
    ref = laneaf_sample(frames[i], load_image(root, frames[i]), CULANE)
    # scale 1.2 of the input, crop at (8, 4) input px = (2, 1) output px: label j samples input 4j + 8 + ...
    p = AugmentParams((346, 998), (8, 4), False, 0.0)
    img, inst = augment_arrays(ref["image"], ref["instance"], p, CULANE, source="cache")
    assert inst.shape == (72, 208) and img.shape == (288, 832, 3)
    assert set(np.unique(inst)) <= set(np.unique(ref["instance"]))
    assert 255 not in inst  # no rotation, no border


def _row_centroid_shift(a: np.ndarray, b: np.ndarray) -> dict[int, float]:
    """Mean column of each lane id in each row of ``a`` minus the same in ``b``, averaged per side of the image
    (-1 left of the centre, 1 right): where two labels disagree by a scale or a vertical shift, the sides differ."""
    out: dict[int, list[float]] = {-1: [], 1: []}
    for r in range(a.shape[0]):
        for lid in set(np.unique(a[r]).tolist()) - {0, 255}:
            ca, cb = np.flatnonzero(a[r] == lid), np.flatnonzero(b[r] == lid)
            if len(ca) and len(cb):
                out[1 if ca.mean() >= a.shape[1] / 2 else -1].append(float(ca.mean() - cb.mean()))
    return {k: float(np.mean(v)) for k, v in out.items() if v}


@pytest.mark.parametrize("params", [((346, 998), (8, 4)), ((317, 915), (40, 20)), ((330, 950), (0, 0))])
def test_zoomed_cache_labels_stay_on_their_image(synth, params):
    """A zoomed and cropped cache label (the output grid warped) sits where the same warp of the full-resolution
    label image puts it, as closely as the two paths agree without any zoom: no systematic shift between a label
    and its image.  (The cache path once read output pixel k as the block of input pixels 4k..4k+3, which moved
    every zoomed label 0.375 output px up and left of its image -- here the left lanes moved 0.65 to 1.7 px more than
    at the identity, now at most 0.25 -- and a model trained on it learned lanes about 0.5 px too far inwards.)"""
    from lanebench.masks import label_image

    root, frames, _ = synth
    for f in frames:
        if sum(len(lane) > 1 for lane in f.lanes) < 2:
            continue
        bgr = load_image(root, f)
        ref = laneaf_sample(f, bgr, CULANE)
        full = label_image(f, CULANE)
        shifts = []
        for p in (AugmentParams.identity(CULANE), AugmentParams(params[0], params[1], False, 0.0)):
            _, from_cache = augment_arrays(ref["image"], ref["instance"], p, CULANE, source="cache")
            _, from_full = augment_arrays(bgr[..., ::-1], full, p, CULANE, source="original")
            shifts.append(_row_centroid_shift(from_cache, from_full))
        identity, zoomed = shifts
        assert set(zoomed) == set(identity) == {-1, 1}, f.image_path
        assert all(abs(zoomed[k] - identity[k]) < 0.35 for k in (-1, 1)), (f.image_path, identity, zoomed)


def test_rotation_border_is_ignore_and_mean_colour(synth):
    root, frames, i = _lane_frame(synth)
    ds = FrameDataset(frames, root, SMALL, augment=Augmentation((0.25, 0.25), 0.0, 10.0, 1.0), seed=0)
    s = ds[i]
    p = ds.params(i)
    assert p.angle != 0 and not p.flip
    mask, inst = s["mask"][0].numpy(), s["instance"].numpy()
    corners = [(0, 0), (0, -1), (-1, 0), (-1, -1)]
    assert all(inst[c] == 255 and mask[c] == 255 for c in corners)
    assert np.all(s["image"][:, 0, 0].numpy() == 0)  # ImageNet mean -> 0 after normalisation
    # the fields are recomputed from the augmented mask, and ignore pixels are background for them
    haf, vaf = affinity_fields(inst, ignore=255)
    np.testing.assert_array_equal(s["haf"][0].numpy(), haf)
    np.testing.assert_array_equal(s["vaf"].numpy(), vaf.transpose(2, 0, 1))
    assert not s["haf"][0].numpy()[inst == 255].any()
    assert set(np.unique(mask)) <= {0.0, 1.0, 255.0} and (mask == 1).any()


def test_augmented_fields_differ_from_the_unaugmented_ones(synth):
    root, frames, i = _lane_frame(synth)
    plain = FrameDataset(frames, root, CULANE)[i]
    aug = FrameDataset(frames, root, CULANE, augment=Augmentation(), seed=1)
    aug.set_epoch(2)
    s = aug[i]
    assert not torch.equal(plain["instance"], s["instance"])
    haf, vaf = affinity_fields(s["instance"].numpy(), ignore=255)
    np.testing.assert_array_equal(s["vaf"].numpy(), vaf.transpose(2, 0, 1))


def test_augmentation_is_a_function_of_seed_epoch_and_index(synth):
    root, frames, _ = synth
    a = FrameDataset(frames, root, SMALL, augment=Augmentation((0.25, 0.3)), seed=7)
    b = FrameDataset(frames, root, SMALL, augment=Augmentation((0.25, 0.3)), seed=7)
    b.set_epoch(3)
    _ = [b[k] for k in range(len(b))]  # other accesses do not shift the draws
    b.set_epoch(0)
    for k in (0, 5):
        assert a.params(k) == b.params(k)
        assert all(torch.equal(x, y) for x, y in zip(a[k].values(), b[k].values(), strict=True))
    a.set_epoch(1)
    assert [a.params(k) for k in range(len(a))] != [b.params(k) for k in range(len(b))]
    c = FrameDataset(frames, root, SMALL, augment=Augmentation((0.25, 0.3)), seed=8)
    assert [c.params(k) for k in range(len(c))] != [b.params(k) for k in range(len(b))]


def test_parameter_draws_follow_the_original_distributions():
    aug = Augmentation()
    draws = [AugmentParams.draw(sample_rng(0, 0, k), CULANE, aug) for k in range(2000)]
    hs, ws = CULANE.scaled_size
    heights = np.array([d.scaled_hw[0] for d in draws])
    assert heights.min() >= round(hs * 0.5) and heights.max() <= round(hs * 0.6)
    assert heights.min() < round(hs * 0.51) and heights.max() > round(hs * 0.59)
    assert all(0 <= d.crop_xy[1] <= d.scaled_hw[0] - 288 and 0 <= d.crop_xy[0] <= d.scaled_hw[1] - 832
               for d in draws)
    flips = np.mean([d.flip for d in draws])
    rotated = np.array([d.angle for d in draws if d.angle != 0])
    assert 0.45 < flips < 0.55 and 0.45 < len(rotated) / len(draws) < 0.55
    assert np.abs(rotated).max() <= 1.0 and rotated.min() < -0.9 and rotated.max() > 0.9


def test_scale_range_below_the_input_scale_is_refused(synth):
    root, frames, _ = synth
    with pytest.raises(ValueError, match="starts below the input scale"):
        FrameDataset(frames, root, SMALL, augment=Augmentation((0.2, 0.3)))
    with pytest.raises(ValueError, match="scale_range"):
        Augmentation((0.6, 0.5))
    with pytest.raises(ValueError, match="flip_p"):
        Augmentation(flip_p=1.5)


def test_frames_of_another_size_are_refused(synth):
    root, frames, _ = synth
    with pytest.raises(ValueError, match="geometry 'laneaf-tusimple'"):
        FrameDataset(frames, root, "laneaf-tusimple")


def test_samples_do_not_depend_on_the_number_of_workers(synth):
    from torch.utils.data import DataLoader

    root, frames, _ = synth
    ds = FrameDataset(frames[:4], root, SMALL, augment=Augmentation((0.25, 0.3)), seed=3)
    ds.set_epoch(1)
    one = next(iter(DataLoader(ds, batch_size=4, num_workers=0)))
    two = next(iter(DataLoader(ds, batch_size=4, num_workers=2)))
    assert all(torch.equal(one[k], two[k]) for k in one)


# ------------------------------------------------------------------------------------------------ cache
@pytest.fixture(scope="module")
def cache(synth, tmp_path_factory):
    laneaf = pytest.importorskip("lanebench.cache.laneaf")
    root, frames, index = synth
    out = tmp_path_factory.mktemp("cache") / "train"
    laneaf.build_laneaf_cache(index, out, geometry="laneaf-culane", root=root, shard_size=3, workers=1,
                              progress=False)
    return out


def test_cache_and_raw_frames_give_the_same_samples(synth, cache):
    root, frames, _ = synth
    raw = FrameDataset(frames, root, CULANE)
    cached = CacheDataset(cache, CULANE)
    assert len(cached) == len(raw) and cached.image_path(3) == frames[3].image_path
    for k in (0, 4, 7):
        a, b = raw[k], cached[k]
        assert all(torch.equal(a[n], b[n]) for n in a), k


def test_augmented_cache_samples_have_recomputed_fields(cache):
    ds = CacheDataset(cache, CULANE, augment=Augmentation(), seed=2)
    ds.set_epoch(4)
    s = ds[1]
    haf, vaf = affinity_fields(s["instance"].numpy(), ignore=255)
    np.testing.assert_array_equal(s["haf"][0].numpy(), haf)
    np.testing.assert_array_equal(s["vaf"].numpy(), vaf.transpose(2, 0, 1))


def test_a_cache_of_another_geometry_is_refused(cache):
    with pytest.raises(ValueError, match=r"differs from 'culane-quarter' in \['input_scale'\]"):
        CacheDataset(cache, SMALL)
    same = dataclasses.replace(CULANE, name="my-culane")  # another name, the same geometry: accepted
    assert len(CacheDataset(cache, same)) == 8


# A process of its own with glibc's default malloc settings (a Python script's): what a DataLoader worker started
# with worker_init and the script's own process have of lanebench.heap's setting.
_WORKER_ENV = """
import json, os
from torch.utils.data import DataLoader, Dataset
from lanebench.baselines.laneaf.data import worker_init
class Env(Dataset):
    def __len__(self):
        return 1
    def __getitem__(self, i):
        return json.dumps({k: v for k, v in os.environ.items() if k.startswith("MALLOC_")})
worker = next(iter(DataLoader(Env(), batch_size=None, num_workers=1, worker_init_fn=worker_init)))
print(json.dumps({"worker": json.loads(worker), "script": [k for k in os.environ if k.startswith("MALLOC_")]}))
"""


def test_worker_init_keeps_freed_memory_in_the_worker_only():
    """The trainer's and the predictor's DataLoader workers keep freed memory for reuse (lanebench.heap); the
    script that starts them is left alone."""
    import json
    import os
    import subprocess
    import sys

    from lanebench import heap

    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", _WORKER_ENV], capture_output=True, text=True, check=True, env=env)
    got = json.loads(out.stdout.splitlines()[-1])
    try:
        glibc = "glibc" in (os.confstr("CS_GNU_LIBC_VERSION") or "").lower()
    except (ValueError, OSError, AttributeError):  # another C library: nothing is set
        glibc = False
    assert got["script"] == []
    assert got["worker"] == ({"MALLOC_MMAP_THRESHOLD_": str(heap.MMAP_THRESHOLD),
                              "MALLOC_TRIM_THRESHOLD_": str(heap.TRIM_THRESHOLD)} if glibc else {})
