"""Does EnchantDance learn? (issue 10 §6) — full-size learning checks (``-m learning``, not in CI) on a
synthetic AIST++-layout dataset (issue 7).

Module fixtures train, on CPU, two tiny Dance VAEs on the same data (``vae_experiment``: the time-local latent
the generation model uses; ``paper_vae_experiment``: the paper's global latent) and, on the first, the tiny
genre-conditioned latent denoiser (``experiment``), on the train split of a synthetic AIST++ folder with four
genres of distinct move vocabularies (krump: stomps, waack: whacks, house: jacks/marches, ballet jazz: port de
bras, half time); then they generate, for every held-out window of the test split (``ch02`` dances on the test
music ids: songs never seen in training), one window with each genre requested and one with the null genre.
The checks, each printing its table (``pytest -s``) with the ground-truth row beside:

1. VAE reconstruction of held-out windows, for both latents: mean joint position error (SMPL FK of the decoded
   219-d vectors against FK of the ground truth, cm) < 0.3 × the data's own variation (mean distance of the
   held-out poses to their mean pose).
2. BAS (Bailando, music → dance, :func:`choreocam.evaluation.beat_align.beat_align_score`) of all the dances
   generated for held-out songs: against their own songs' beats > against the beats of shuffled songs (each
   window paired with a window of a different song) + ``BAS_MARGIN`` (0.03).
3. Genre: a nearest-centroid/logistic classifier (:mod:`choreocam.evaluation.genre_motion`) trained on the
   ground-truth train windows rates dances generated with a requested genre (every genre requested for every
   held-out song) as that genre more often than the same songs' null-genre generations, which are rated
   against the same requests (chance = 1/4 when the null-genre dance follows only the music).
4. BAS of the EDGE-style baseline (issue 10 §5: x₀-prediction on the 151-d motion with its four losses, d 64,
   4 decoder layers, 3000 steps) trained on the same data (``edge_experiment``): own songs > shuffled songs by
   a margin. Still open (``open_issue``): margin +0.034 with seed 0 (0.259 vs 0.225), −0.011 with seed 1
   (0.233 vs 0.244); the same model after 5 steps: −0.004.

Training choices: motion z-scored per channel (fit on the train windows), L2 reconstruction, dropout off; a
32-minute dataset with train windows every 4 frames (about 6000); every song in one music style (``funk``, no
genre's own), so that only the genre condition can say which vocabulary to dance (the music's tempo hints a
little). The VAEs are the ``tiny`` preset widened to d 64 with its small-budget options (pre-norm, sinusoidal
position init, log σ² offset −6): the paper's layout with 4 global tokens (256 numbers, the paper's latent
size), and the generation model's with 20 time-local tokens (``latent_layout="local"``: token k encodes frames
4k … 4k + 3). The denoiser (4 layers, d 64) standardises the music features (``music_norm``), puts each latent
token at its segment's music position (``latent_frames``) with its segment's mean music token added
(``latent_music``), predicts the clean latent (``prediction="x0"``), trains on the VAE posteriors computed once
(:class:`~choreocam.training.dance_tasks.LatentWindowBatches`) and samples with its EMA weights (0.999).
Sizes: 20 fps (every 3rd 60-fps frame, ChoreoSpectrum3D's rate) and 80-frame (4-s) windows keep the CPU
cost down.

Measured (2 cores, one thread per run, 3000 denoiser steps): VAE held-out error 0.254–0.258 of the variation
(global) and 0.095 (local); BAS own vs shuffled 0.297 vs 0.221 (denoiser seed 0), 0.289 vs 0.222 (seed 1),
0.281 vs 0.227 (seed 2) against the ground truth's 0.423 vs 0.276–0.285; the genre check 0.93 against 0.25
(every seed).

Found while developing (same data, BAS own vs shuffled): the paper's setting — one global latent (here 4 tokens)
and ε-prediction — does not learn the beats at CPU budgets: 0.210 vs 0.217 (genre check 0.73), no better with a KL
weight of 1e-2, guidance 4, 6000–9000 steps, the local latent (0.277 vs 0.276), ``latent_music`` (0.274 vs 0.272)
or v-prediction (0.221 vs 0.230 global, 0.263 vs 0.264 local); x₀-prediction on the global latent neither (0.213 vs
0.231), nor on the local latent without ``latent_music`` (0.248 vs 0.256). A probe of the trained local models'
clean-latent error on windows noised to a given step, with their own song's music, another song's or none, shows
why. With ε the music's presence helps but not its timing, on train and held-out windows alike (t = 500: 0.341 own
vs 0.344 other song, 0.466 none). With v the train windows' own music helps far more than another song's (t = 999:
0.76 vs 0.87) but the held-out songs' not at all (0.872 vs 0.866): the model memorises its 20 training songs. The ε
loss weights the clean latent's error by ᾱ/(1 − ᾱ) (≈ 0.005 at t = 999), v's by 1/(1 − ᾱ), x₀'s uniformly: only x₀
learns, from the noisy steps where the music must decide where the moves go, a timing that carries over to new
songs (held-out, t = 500: 0.136 own vs 0.170 other song). The global latent mixes the beat phase with the move
content (its reconstructions score BAS 0.33 vs 0.26; the local ones 0.414 vs 0.270). The decoded losses
(``decoded_weight``, ``decoded_velocity_weight`` = 1 with v-prediction): 0.273 vs 0.257, at 1.7× the step time.
With the release's post-norm layers, U(0, 1) position tables and no log σ² offset, the VAE stays at ≈ 0.7 of the
variation after 1500 steps (σ stays ≈ 1: the final LayerNorm shares its bias between μ and log σ², which Adam moves
by ~lr per step); with 236 train windows (8 minutes, stride 12) it could not generalise (PCA with 256 components:
0.39). With raw music features the denoiser ignored the genre one-hot: the raw MFCCs are ~100× the one-hot and beat
channels.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import torch

from choreocam.audio.aistpp import AISTPP_GENRES, parse_aistpp_name
from choreocam.audio.beats import beats
from choreocam.audio.io import load_audio
from choreocam.data.aistpp import AistppProtocol, AistppWindowDataset, collate_dance_windows
from choreocam.data.representations import decode_edge151, decode_enchantdance219
from choreocam.data.windows import WindowSpec
from choreocam.evaluation.beat_align import beat_align_score, motion_beats
from choreocam.evaluation.genre_motion import fit_genre_classifier, genre_motion_features
from choreocam.geometry.smpl import smpl_forward_kinematics
from choreocam.models.dance_denoiser import latent_denoiser_preset, music_feature_stats
from choreocam.models.dance_vae import dance_vae_preset
from choreocam.models.edge_denoiser import edge_denoiser_preset
from choreocam.pipelines.synth_smpl import synth_aistpp
from choreocam.training.config import TrainConfig
from choreocam.training.dance_tasks import (
    DanceVAETask,
    DanceVAETaskConfig,
    DanceWindowBatches,
    EdgeTask,
    EdgeTaskConfig,
    LatentDiffusionTask,
    LatentTaskConfig,
    LatentWindowBatches,
    fit_motion_normalizer,
    load_edge_dance,
    load_latent_dance,
    sample_edge_dance,
    sample_latent_dance,
)
from choreocam.training.engine import fit

# The VAE, BAS and genre checks of the latent model are full-size learning runs (two VAEs ~8 min each, the
# denoiser ~9 min on 2 cores): ``pytest -m learning``, not in CI, whose small versions are
# tests/training/test_small_learning.py. The EDGE baseline's BAS check does not pass robustly at CPU budgets: it is
# marked open_issue (``pytest -m open_issue``).
pytestmark = [pytest.mark.timeout(3600)]

SEED = 0
GENRES = ("KR", "WA", "HO", "JB")  # distinct vocabularies (synth/smpl_dance.py GENRES)
FPS = 20.0
FRAMES = 80  # 4 s
TRAIN_STRIDE = 4
TEST_STRIDE = 20
MINUTES = 32.0  # synthetic motion in all splits
D_MODEL = 64
PAPER_LATENT = 4  # the reconstruction check of the paper's layout: 4 global tokens of d 64 (its 256 numbers)
N_LATENT = 20  # the generation model's VAE: a time-local latent, one token per 4-frame segment
LATENT_LAYOUT = "local"
LATENT_MUSIC = True  # each latent token also gets its segment's mean music token
PREDICTION = "x0"  # the denoiser predicts the clean latent (the paper's ε does not learn the beats here)
BAS_MARGIN = 0.03
VAE_STEPS = 2500
LATENT_STEPS = 3000
LATENT_EMA = 0.999  # sample with the EMA weights
MUSIC_NORM = True  # standardised music features (raw MFCCs swamp the beat channels)
BATCH = 32
LR = 2e-3
SAMPLE_STEPS = 50
GUIDANCE = 2.0
MUSIC_DROP = 0.3  # rows that keep only the genre: where the model learns to use it (genres and songs co-vary)
GENRE_DROP = 0.1
NULL_DROP = 0.1
LATENT_TARGET = "sample"
KL_WEIGHT = 1e-4  # the release's
EDGE_STEPS = 3000  # the EDGE-style baseline's BAS check: d 64, 4 decoder layers, EMA weights
EDGE_LAYERS = 4
EDGE_SAMPLES = 5  # generations per held-out window
EDGE_MARGIN = 0.01
MUSIC_STYLE = "funk"  # every song in one style (none of the four genres' own): the music does not give the genre away


def _protocol(stride: int) -> AistppProtocol:
    return AistppProtocol(f"enchantdance-{FPS:g}fps", WindowSpec(FRAMES, stride, fps=FPS), int(60 // FPS),
                          "enchantdance219")


def _joints(vectors: torch.Tensor | np.ndarray) -> np.ndarray:
    """SMPL joints (…, T, 24, 3) of 219-d vectors (matrices projected to SO(3))."""
    frames = decode_enchantdance219(np.asarray(vectors, dtype=np.float64))
    return np.asarray(smpl_forward_kinematics(frames.rotations, frames.translation, rotation_format="matrix"))


def _train_cfg(steps: int, seed: int, ema: float = 0.0) -> TrainConfig:
    return TrainConfig(optimizer="adamw", lr=LR, weight_decay=0.0, batch_size=BATCH, max_steps=steps,
                       accelerator="cpu", devices=1, log_every=100, checkpoint_every=10**6, val_every=None,
                       seed=seed, loggers=("csv",), ema_decay=ema)


def _song_beats(root: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Beat frames (at FPS) of each test song, from the audio (choreocam.audio.beats)."""
    out = {}
    for name in names:
        mid = parse_aistpp_name(name).music_id
        if mid not in out:
            y, sr = load_audio(root / "music" / f"{mid}.wav", sr=None)
            out[mid] = np.asarray(beats(y, sr=sr, fps=FPS).beat_frames, dtype=np.int64)
    return out


def _window_beats(song_beats: np.ndarray, start: int) -> np.ndarray:
    b = song_beats - start
    return b[(b >= 0) & (b < FRAMES)]


def _bas(joints: np.ndarray, beat_sets: list[np.ndarray]) -> float:
    return float(np.mean([beat_align_score(j, b, fps=FPS) for j, b in zip(joints, beat_sets, strict=True)]))


def _bas_rows(root: Path, test: AistppWindowDataset, tb: object, j_gt: np.ndarray, j_gen: np.ndarray,
              seed: int) -> dict:
    """BAS of the ground truth and of ``j_gen`` (k generations per window, window-minor) against each window's
    own song and a shuffled one (a window of a different song, drawn once per window), with beat counts."""
    song_beats = _song_beats(root, list(test.names))
    mids = [parse_aistpp_name(test.names[s]).music_id for s in tb.sequence.numpy()]
    own = [_window_beats(song_beats[m], int(st)) for m, st in zip(mids, tb.start.numpy(), strict=True)]
    rng = np.random.default_rng(seed)
    n = len(own)
    shuffled = [own[int(rng.choice([k for k in range(n) if mids[k] != mids[i]]))] for i in range(n)]
    reps = len(j_gen) // n
    return {"gt_own": _bas(j_gt, own), "gt_shuffled": _bas(j_gt, shuffled),
            "gen_own": _bas(j_gen, own * reps), "gen_shuffled": _bas(j_gen, shuffled * reps),
            "music_beats": float(np.mean([len(b) for b in own])),
            "gt_motion_beats": float(np.mean([len(motion_beats(j, fps=FPS)) for j in j_gt])),
            "gen_motion_beats": float(np.mean([len(motion_beats(j, fps=FPS)) for j in j_gen]))}


def _print_bas(title: str, b: dict) -> None:
    width = max(len(title) + 3, 12)
    print(f"\n{'[' + title + ']':{width}s}{'own song':>10s}{'shuffled':>10s}{'margin':>9s}")
    for name, key in (("GT dances", "gt"), ("generated", "gen")):
        own, shuffled = b[f"{key}_own"], b[f"{key}_shuffled"]
        print(f"{name:{width}s}{own:10.4f}{shuffled:10.4f}{own - shuffled:9.4f}")
    print(f"beats per window: music {b['music_beats']:.1f}, GT motion {b['gt_motion_beats']:.1f}, generated motion "
          f"{b['gen_motion_beats']:.1f}")


def run_vae_experiment(workdir: Path, seed: int = SEED, *, n_latent: int = N_LATENT,
                       layout: str = LATENT_LAYOUT, root: Path | None = None) -> dict:
    """Build the data (or reuse the one at ``root``) and train the VAE; score its held-out reconstruction."""
    t_start = time.perf_counter()
    timings = {}
    if root is None:
        root = workdir / "aistpp"
        synth_aistpp(root, preset="small", seed=seed, genres=GENRES, minutes=MINUTES,
                     music_style=MUSIC_STYLE or None)
    train = AistppWindowDataset(root, split="train", protocol=_protocol(TRAIN_STRIDE), music_kind="fact35")
    test = AistppWindowDataset(root, split="test", protocol=_protocol(TEST_STRIDE), music_kind="fact35")
    timings["data"] = time.perf_counter() - t_start
    code_of = {AISTPP_GENRES.index(g): k for k, g in enumerate(GENRES)}
    genre_map = tuple(code_of.get(i, -1) for i in range(len(AISTPP_GENRES)))

    # 1. the VAE
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    vae_cfg = dance_vae_preset("tiny", d_model=D_MODEL, ffn_dim=2 * D_MODEL, dropout=0.0, n_latent_tokens=n_latent,
                               latent_layout=layout)
    norm = fit_motion_normalizer(train, kind="zscore")
    vae_task = DanceVAETask(DanceVAETaskConfig(model=vae_cfg, reconstruction="l2", kl_weight=KL_WEIGHT),
                            normalizer=norm)
    res = fit(vae_task, DanceWindowBatches(train), None, _train_cfg(VAE_STEPS, seed), workdir / "vae")
    vae = res.task.model.eval()
    timings["vae"] = time.perf_counter() - t0
    tb = collate_dance_windows([test[i] for i in range(len(test))])
    x = tb.motion
    with torch.no_grad():
        mu, _ = vae.encode(norm.transform(x))
        x_rec = norm.inverse(vae.decode(mu, FRAMES))
    j_gt, j_rec = _joints(x), _joints(x_rec)
    rec_err = float(np.linalg.norm(j_gt - j_rec, axis=-1).mean()) * 100
    variation = float(np.linalg.norm(j_gt - j_gt.reshape(-1, 24, 3).mean(axis=0), axis=-1).mean()) * 100
    timings["total"] = time.perf_counter() - t_start
    return {"rec_err_cm": rec_err, "variation_cm": variation, "timings": timings, "n_train": len(train),
            "latent": f"{n_latent} {layout} tokens of d {D_MODEL}",
            "n_test": len(test), "root": root, "train": train, "test": test, "norm": norm, "vae": vae, "tb": tb,
            "j_gt": j_gt, "code_of": code_of, "genre_map": genre_map}


def run_generation_experiment(workdir: Path, v: dict, seed: int = SEED) -> dict:
    """Train the latent denoiser on the VAE of :func:`run_vae_experiment`, generate for the held-out songs and
    score BAS and genre."""
    root, train, test, norm, vae, tb, j_gt = (v[k] for k in ("root", "train", "test", "norm", "vae", "tb", "j_gt"))
    code_of, genre_map = v["code_of"], v["genre_map"]
    t_start = time.perf_counter()
    timings = {}
    # 2. the latent denoiser on top (genre-conditioned; music and genre dropped for guidance)
    t0 = time.perf_counter()
    torch.manual_seed(seed + 1)
    local = vae.config.latent_layout == "local"
    den_cfg = latent_denoiser_preset("tiny", d_model=D_MODEL, n_latent_tokens=vae.config.n_latent_tokens,
                                     ffn_dim=2 * D_MODEL, n_layers=4, music_dim=35, n_genres=len(GENRES), dropout=0.0,
                                     music_encoder_dim=D_MODEL, music_encoder_ffn_dim=2 * D_MODEL,
                                     time_embed_dim=D_MODEL, music_norm=MUSIC_NORM, prediction=PREDICTION,
                                     latent_frames=FRAMES if local else 0, latent_music=LATENT_MUSIC and local)
    lat_task = LatentDiffusionTask(LatentTaskConfig(denoiser=den_cfg, genre_map=genre_map, music_drop=MUSIC_DROP,
                                                    genre_drop=GENRE_DROP, null_drop=NULL_DROP,
                                                    latent_target=LATENT_TARGET), vae, normalizer=norm,
                                    music_stats=music_feature_stats(train[i].music for i in range(len(train)))
                                    if MUSIC_NORM else None)
    latents = LatentWindowBatches(train, vae, normalizer=norm)  # the frozen encoder's posteriors, computed once
    fit(lat_task, latents, None, _train_cfg(LATENT_STEPS, seed, ema=LATENT_EMA), workdir / "latent")
    model, _, _ = load_latent_dance(workdir / "latent", ema=LATENT_EMA > 0)
    model.eval()
    timings["latent"] = time.perf_counter() - t0

    # generation for the held-out songs
    t0 = time.perf_counter()
    music = tb.music
    n = music.shape[0]
    own = torch.tensor([code_of[int(g)] for g in tb.genre])
    g = len(GENRES)
    requested = torch.arange(g).repeat_interleave(n)  # every genre for every window
    music_all = torch.cat([music.repeat(g, 1, 1), music])
    genre_all = torch.cat([requested, torch.full((n,), -1)])
    gen = sample_latent_dance(model, music_all, genre_all, steps=SAMPLE_STEPS, guidance=GUIDANCE,
                              generator=torch.Generator().manual_seed(seed + 2), normalizer=norm)
    j_all = _joints(gen.motion)
    j_req, j_null = j_all[: g * n], j_all[g * n:]
    timings["generate"] = time.perf_counter() - t0

    # BAS against own / shuffled songs (a derangement across different songs)
    bas = _bas_rows(root, test, tb, j_gt, j_all, seed)

    # genre classifier on the ground-truth train windows
    trb = DanceWindowBatches(train).get_batch(np.arange(len(train)))
    f_train = genre_motion_features(_joints(trb["motion"]), fps=FPS)
    y_train = np.array([code_of[int(v)] for v in trb["genre"]])
    clf = fit_genre_classifier(f_train, y_train, n_classes=g)
    y_req = requested.numpy()
    pred_req = clf.predict(genre_motion_features(j_req, fps=FPS))
    pred_null = clf.predict(genre_motion_features(j_null, fps=FPS))
    genre = {"gt_test_acc": clf.accuracy(genre_motion_features(j_gt, fps=FPS), own.numpy()),
             "train_acc": clf.accuracy(f_train, y_train),
             "cond_rate": float(np.mean(pred_req == y_req)),
             "null_rate": float(np.mean(np.tile(pred_null, g) == y_req)),
             "cond_own_rate": float(np.mean(pred_req.reshape(g, n)[own.numpy(), np.arange(n)] == own.numpy())),
             "null_own_rate": float(np.mean(pred_null == own.numpy())),
             "per_genre": [float(np.mean(pred_req[y_req == k] == k)) for k in range(g)]}
    timings["total"] = time.perf_counter() - t_start
    return {"bas": bas, "genre": genre, "timings": timings, "n_test": n}


def run_edge_experiment(workdir: Path, v: dict, seed: int = SEED) -> dict:
    """Train the EDGE-style baseline (issue 10 §5: x₀-prediction on the 151-d motion, its four losses) on the same
    data, generate for the held-out songs and score BAS as :func:`run_generation_experiment` does."""
    root = v["root"]
    t_start = time.perf_counter()

    def protocol(stride: int) -> AistppProtocol:
        return AistppProtocol(f"edge-{FPS:g}fps", WindowSpec(FRAMES, stride, fps=FPS), int(60 // FPS), "edge151")

    train = AistppWindowDataset(root, split="train", protocol=protocol(TRAIN_STRIDE), music_kind="fact35")
    test = AistppWindowDataset(root, split="test", protocol=protocol(TEST_STRIDE), music_kind="fact35")
    norm = fit_motion_normalizer(train)  # EDGE's min–max scaler
    torch.manual_seed(seed)
    cfg = edge_denoiser_preset("edge-tiny", music_features="fact35", seq_len=FRAMES, d_model=D_MODEL,
                               ffn_dim=2 * D_MODEL, n_decoder_layers=EDGE_LAYERS, dropout=0.0)
    task = EdgeTask(EdgeTaskConfig(model=cfg, music_drop=0.25), normalizer=norm)  # EDGE's dropout and losses
    fit(task, DanceWindowBatches(train), None, _train_cfg(EDGE_STEPS, seed, ema=LATENT_EMA), workdir / "edge")
    model, norm, _ = load_edge_dance(workdir / "edge", ema=True)
    train_s = time.perf_counter() - t_start
    tb = collate_dance_windows([test[i] for i in range(len(test))])
    gen = sample_edge_dance(model, tb.music.repeat(EDGE_SAMPLES, 1, 1), steps=SAMPLE_STEPS, guidance=GUIDANCE,
                            generator=torch.Generator().manual_seed(seed + 2), normalizer=norm)

    def joints(vectors: torch.Tensor) -> np.ndarray:
        return np.asarray(decode_edge151(np.asarray(vectors, dtype=np.float64)).joints())

    j_gt, j_gen = joints(tb.motion), joints(gen)
    return {**_bas_rows(root, test, tb, j_gt, j_gen, seed), "n_test": len(test),
            "timings": {"train": train_s, "total": time.perf_counter() - t_start}}


@pytest.fixture(scope="module")
def vae_experiment(tmp_path_factory):
    """The generation model's VAE (time-local latent); builds the data."""
    return run_vae_experiment(tmp_path_factory.mktemp("dance_vae"))


@pytest.fixture(scope="module")
def paper_vae_experiment(vae_experiment, tmp_path_factory):
    """The paper's latent layout (global tokens) on the same data."""
    return run_vae_experiment(tmp_path_factory.mktemp("dance_vae_paper"), n_latent=PAPER_LATENT, layout="global",
                              root=vae_experiment["root"])


@pytest.fixture(scope="module")
def experiment(vae_experiment, tmp_path_factory):
    return run_generation_experiment(tmp_path_factory.mktemp("dance_latent"), vae_experiment)


@pytest.mark.learning
@pytest.mark.parametrize("which", ["paper_vae_experiment", "vae_experiment"])
def test_vae_reconstructs_held_out_windows(which, request):
    e = request.getfixturevalue(which)
    ratio = e["rec_err_cm"] / e["variation_cm"]
    print(f"\n[VAE, {e['latent']}] {e['n_train']} train / {e['n_test']} held-out windows; timings (s) "
          f"{ {k: round(v, 1) for k, v in e['timings'].items()} }")
    print(f"{'':24s}{'joint error cm':>16s}")
    print(f"{'GT (held-out variation)':24s}{e['variation_cm']:16.2f}")
    print(f"{'VAE reconstruction':24s}{e['rec_err_cm']:16.2f}   ratio {ratio:.3f} (< 0.3)")
    assert ratio < 0.3


@pytest.fixture(scope="module")
def edge_experiment(vae_experiment, tmp_path_factory):
    return run_edge_experiment(tmp_path_factory.mktemp("dance_edge"), vae_experiment)


@pytest.mark.open_issue
def test_edge_baseline_follows_its_songs_beats(edge_experiment):
    """The per-frame baseline's dances follow their own songs' beats (not robust at this budget: open_issue)."""
    b = edge_experiment
    print(f"\n{b['n_test']} held-out windows × {EDGE_SAMPLES}; timings (s) "
          f"{ {k: round(v, 1) for k, v in b['timings'].items()} }")
    _print_bas("BAS, EDGE baseline", b)
    assert b["gt_own"] > b["gt_shuffled"] + 0.05
    assert b["gen_own"] > b["gen_shuffled"] + EDGE_MARGIN


@pytest.mark.learning
def test_generated_dances_follow_their_songs_beats(experiment):
    b = experiment["bas"]
    print(f"\n{experiment['n_test']} held-out windows × {len(GENRES) + 1} (every genre and the null genre); "
          f"timings (s) { {k: round(v, 1) for k, v in experiment['timings'].items()} }")
    _print_bas("BAS", b)
    assert b["gt_own"] > b["gt_shuffled"] + 0.05  # the data itself is beat-aligned (else the check means nothing)
    assert b["gen_own"] > b["gen_shuffled"] + BAS_MARGIN


@pytest.mark.learning
def test_genre_condition_produces_the_genres_vocabulary(experiment):
    r = experiment["genre"]
    print(f"\n[genre] classifier: train acc {r['train_acc']:.3f}, GT held-out acc {r['gt_test_acc']:.3f} (GT row)")
    print(f"{'':34s}{'rated as requested':>20s}")
    print(f"{'genre-conditioned (all genres)':34s}{r['cond_rate']:20.3f}   per genre "
          f"{[round(v, 2) for v in r['per_genre']]}")
    print(f"{'null genre (same requests)':34s}{r['null_rate']:20.3f}")
    print(f"{'conditioned, song genre only':34s}{r['cond_own_rate']:20.3f}")
    print(f"{'null genre, song genre':34s}{r['null_own_rate']:20.3f}")
    assert r["gt_test_acc"] > 0.6  # the classifier recognises held-out GT dances
    assert r["cond_rate"] > r["null_rate"] + 0.15  # well above what the music alone gives
