import threading

import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.types import Detections
from perception.onnx_io import ModelError
from perception.sam import SamConfig, SamDecoder, SamEncoder, SamSegmenter
from tests.perception.onnx_graphs import depth_model, sam_decoder, sam_encoder

H, W, S = 240, 320, 256
BOXES = np.array(
    [[40.0, 30.0, 120.0, 90.0], [200.5, 140.2, 260.0, 230.0], [-3.0, 200.0, 30.0, 239.5]]
)


def _dets() -> Detections:
    n = len(BOXES)
    return Detections(
        0.0, Frame.CAM_LEFT_OPTICAL, BOXES, np.ones(n), np.zeros(n, np.int64), np.arange(n)
    )


def _image(seed: int = 0) -> np.ndarray:
    """A scene with structure at the thumbnail's scale (blobs of colour)."""
    import cv2

    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
    return np.asarray(cv2.resize(coarse, (W, H), interpolation=cv2.INTER_CUBIC), np.uint8)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("sam")
    return sam_encoder(d / "enc.onnx", S), sam_decoder(d / "dec.onnx", S, H, W)


def _ellipse(box: np.ndarray, bi: np.ndarray) -> np.ndarray:
    """The inscribed ellipse of a pixel-centre box, on the crop ``box_int_px``."""
    x1, y1, x2, y2 = box + 0.5  # continuous edges
    ys, xs = np.mgrid[bi[1] : bi[3], bi[0] : bi[2]] + 0.5
    cx, cy, a, b = (x1 + x2) / 2, (y1 + y2) / 2, (x2 - x1) / 2, (y2 - y1) / 2
    inside = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
    return (((xs - cx) / a) ** 2 + ((ys - cy) / b) ** 2 < 1.0) & inside


def test_sam_export_layout_box_prompts_give_the_decoders_masks(models):
    enc, dec = SamEncoder(models[0]), SamDecoder(models[1], S)
    assert enc.size_px == S and enc.input_name == "images"
    x = enc.preprocess(_image())
    # Longest side to S: 320 -> 256, 240 -> 192 rows; the rest is zero padding.
    assert x.shape == (1, 3, S, S) and np.all(x[0, :, 192:, :] == 0) and np.any(x[0, :, 191, :])
    emb = enc.encode(_image(), 1.0)
    assert emb.value.shape == (1, 256, 64, 64) and emb.image_hw == (H, W)
    dets = _dets()
    masks = dec.masks(emb, dets)
    for m, b, bi in zip(masks, dets.xyxy_px, dets.box_int_px, strict=True):
        want = _ellipse(b, bi)
        assert m.shape == (bi[3] - bi[1], bi[2] - bi[0])
        iou = (m & want).sum() / max((m | want).sum(), 1)
        print(f"box {b}: mask {m.sum()} px, ellipse {want.sum()} px, IoU {iou:.4f}")
        assert iou > 0.97


def test_every_n_schedule_reuses_embeddings_and_falls_back_when_the_image_changed(models):
    enc, dec = SamEncoder(models[0]), SamDecoder(models[1], S)
    calls = []

    def encode(img, t):
        calls.append(t)
        return enc.encode(img, t)

    seg = SamSegmenter(
        encode, dec.masks, SamConfig(schedule="every_n", every_n_frames=5, max_embedding_age_s=0.5)
    )
    img = _image()
    sources = []
    for k in range(8):  # 10 Hz: frames 0 and 5 are encoded
        rng = np.random.default_rng(100 + k)
        noisy = np.clip(img.astype(int) + rng.integers(-2, 3, img.shape), 0, 255).astype(np.uint8)
        sources.append(seg.segment(noisy, _dets(), 0.1 * k).source)
    print(sources, calls)
    assert calls == [0.0, pytest.approx(0.5)]
    assert sources == ["sam"] * 8
    # A different scene: the embedding of the old one is not reused.
    r = seg.segment(_image(seed=9), _dets(), 0.85)
    assert r.source == "fallback" and np.isnan(r.embedding_age_s)
    # Too old (frame 5 at 0.5 s, now 1.05 s > 0.5 s): fallback again.
    assert seg.segment(img, _dets(), 1.05).source == "fallback"
    assert (seg.sam_frames, seg.fallback_frames, seg.encodes) == (8, 2, 2)


def test_async_encoder_never_blocks_and_the_newest_frame_wins(models):
    enc, dec = SamEncoder(models[0]), SamDecoder(models[1], S)
    gate, started = threading.Event(), threading.Event()
    encoded = []

    def slow_encode(img, t):
        started.set()
        gate.wait(10.0)  # stands in for a 0.8 s MobileSAM encoder
        encoded.append(t)
        return enc.encode(img, t)

    seg = SamSegmenter(slow_encode, dec.masks, SamConfig(max_embedding_age_s=5.0))
    try:
        img = _image()
        first = [seg.segment(img, _dets(), 0.0)]
        assert started.wait(10.0)  # the worker took frame 0 and is busy with it
        first += [seg.segment(img, _dets(), 0.04 * k) for k in range(1, 5)]
        # The encoder is stuck on frame 0; every call returned at once with fallback masks.
        assert [r.source for r in first] == ["fallback"] * 5
        assert all(len(r.masks) == 3 for r in first)
        gate.set()
        assert seg.wait_idle(10.0)
        print("encoded stamps", encoded)
        # Frame 0 (already running) and frame 4 (the newest pending); frames 1-3 were dropped.
        assert encoded == [0.0, pytest.approx(0.16)]
        r = seg.segment(img, _dets(), 0.2)
        assert r.source == "sam" and r.embedding_age_s == pytest.approx(0.04)
    finally:
        seg.close()


def test_encoder_failure_surfaces_on_the_next_frame(models):
    dec = SamDecoder(models[1], S)

    def broken(img, t):
        raise ModelError("enc.onnx: encoder inference failed: out of memory")

    seg = SamSegmenter(broken, dec.masks, SamConfig())
    try:
        seg.segment(_image(), _dets(), 0.0)
        seg.wait_idle(5.0)
        with pytest.raises(ModelError, match="out of memory"):
            seg.segment(_image(), _dets(), 0.04)
    finally:
        seg.close()


def test_wrong_sam_files_are_reported(models, tmp_path):
    with pytest.raises(ModelError, match=r"dec\.onnx: expected one encoder input images/image"):
        SamEncoder(models[1])
    with pytest.raises(ModelError, match=r"enc\.onnx: expected decoder inputs has_mask_input"):
        SamDecoder(models[0], S)
    other = depth_model(tmp_path / "d.onnx", 8, 8, 0.0, 1.0, 0.0)
    with pytest.raises(ModelError, match=r"d\.onnx: expected an output image_embeddings"):
        SamEncoder(other)
    with pytest.raises(ValueError, match="encoder_path/decoder_path"):
        SamSegmenter.from_config(SamConfig())


def test_boxes_are_decoded_only_where_the_fish_has_not_moved_and_within_the_cap(models):
    enc, dec = SamEncoder(models[0]), SamDecoder(models[1], S)
    cfg = SamConfig(schedule="every_n", every_n_frames=100, max_decoded_boxes=2)
    seg = SamSegmenter(enc.encode, dec.masks, cfg)
    img = _image()
    first = seg.segment(img, _dets(), 0.0)
    areas = (BOXES[:, 2] - BOXES[:, 0]) * (BOXES[:, 3] - BOXES[:, 1])
    print("decoded", first.decoded, "areas", areas)
    # Cap 2: the two largest boxes are decoded, the smallest is segmented in-box.
    assert first.decoded.tolist() == [True, True, False]
    moved = img.copy()
    moved[30:90, 40:120] = 255 - moved[30:90, 40:120]  # something moved inside box 0
    r = seg.segment(moved, _dets(), 0.1)
    print("after a change in box 0:", r.decoded)
    assert r.decoded.tolist() == [False, True, True]
    want = _ellipse(BOXES[1], _dets().box_int_px[1])
    assert (r.masks[1] == want).mean() > 0.99
