// choreocam's browser player: a model, its dance, the camera and the song, played by babylon-mmd
// (MMD-exact playback, Bullet physics in WebAssembly), with a seek bar, a shot strip, a free
// orbit view that draws the camera, and a read-only test hook (window.choreocamPlayer).
//
// Everything comes from the local server: /manifest.json names the files, /files/... and
// /ext/... serve them, /player/... serves this bundle. Nothing is fetched from elsewhere.

import { Engine } from "@babylonjs/core/Engines/engine";
import { Scene } from "@babylonjs/core/scene";
import { ArcRotateCamera } from "@babylonjs/core/Cameras/arcRotateCamera";
import { HemisphericLight } from "@babylonjs/core/Lights/hemisphericLight";
import { DirectionalLight } from "@babylonjs/core/Lights/directionalLight";
import { Color3, Color4 } from "@babylonjs/core/Maths/math.color";
import { Matrix, Vector3 } from "@babylonjs/core/Maths/math.vector";
import { CreateLineSystem, CreateLines } from "@babylonjs/core/Meshes/Builders/linesBuilder";
import { CreateGround } from "@babylonjs/core/Meshes/Builders/groundBuilder";
import { StandardMaterial } from "@babylonjs/core/Materials/standardMaterial";
import { LoadAssetContainerAsync } from "@babylonjs/core/Loading/sceneLoader";
import "babylon-mmd/esm/Loader/mmdModelLoader"; // registers the MMD material builder
import "babylon-mmd/esm/Loader/mmdStandardMaterial";
import "babylon-mmd/esm/Loader/pmxLoader";
import "babylon-mmd/esm/Loader/pmdLoader";
import "babylon-mmd/esm/Loader/mmdOutlineRenderer";
import "babylon-mmd/esm/Runtime/Animation/mmdRuntimeCameraAnimation";
import "babylon-mmd/esm/Runtime/mmdRuntimeShared"; // the default material proxy (material morphs)
import "babylon-mmd/esm/Runtime/Animation/mmdRuntimeModelAnimation";
import { VmdLoader } from "babylon-mmd/esm/Loader/vmdLoader";
import { PmdReader } from "babylon-mmd/esm/Loader/Parser/pmdReader";
import { PmxObject } from "babylon-mmd/esm/Loader/Parser/pmxObject";
import { MmdCamera } from "babylon-mmd/esm/Runtime/mmdCamera";
import { MmdRuntime } from "babylon-mmd/esm/Runtime/mmdRuntime";
import { GetMmdWasmInstance } from "babylon-mmd/esm/Runtime/Optimized/mmdWasmInstance";
import { MmdWasmInstanceTypeSPR } from "babylon-mmd/esm/Runtime/Optimized/InstanceType/singlePhysicsRelease";
import { MultiPhysicsRuntime } from "babylon-mmd/esm/Runtime/Optimized/Physics/Bind/Impl/multiPhysicsRuntime";
import { MmdBulletPhysics } from "babylon-mmd/esm/Runtime/Optimized/Physics/mmdBulletPhysics";
import { StreamAudioPlayer } from "babylon-mmd/esm/Runtime/Audio/streamAudioPlayer";
import { OffsetAudioPlayer } from "./offset_player.js";
import { buildShotStrip, formatTime } from "./ui.js";

const FPS = 30; // babylon-mmd's frame time is in 30-fps frames, as MMD's
const t0 = performance.now();
const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);

function setStatus(text, isError = false) {
  const el = $("status");
  el.textContent = text;
  el.classList.toggle("error", isError);
  el.hidden = text === "";
}

/** A readable reason from what a loader rejected with (an Error, a request, a load-error object). */
function describeError(err) {
  if (err === null || err === undefined) return "unknown error";
  const req = err.request || err.target || err;
  if (typeof req.status === "number" && req.status >= 400) return `HTTP ${req.status}`;
  if (err.message) return err.message;
  if (typeof err === "string") return err;
  try { return JSON.stringify(err); } catch { return String(err); }
}

/** Run one loading step; a failure names the file. */
async function step(what, url, fn) {
  setStatus(`loading the ${what}…`);
  try { return await fn(); } catch (err) { throw new Error(`${url}: ${what} did not load (${describeError(err)})`); }
}

async function fetchManifest() {
  const res = await fetch(params.get("manifest") || "/manifest.json", { cache: "no-store" });
  if (!res.ok) throw new Error(`manifest: HTTP ${res.status}`);
  return res.json();
}

/** Eye, axes and vertical field of view of a camera, left-handed (babylon's and MMD's frame). */
function cameraPose(camera) {
  const world = new Matrix();
  camera.getViewMatrix(true).invertToRef(world);
  const m = world.m;
  return {
    position: [m[12], m[13], m[14]],
    right: [m[0], m[1], m[2]],
    up: [m[4], m[5], m[6]],
    forward: [m[8], m[9], m[10]],
    fov: camera.fov * 180 / Math.PI,
  };
}

/** babylon-mmd 1.3.0 gives PMD knees PMX Editor's limit table (-180..-0.5) in degrees where its IK solver reads
 * radians, so a PMD model's knees never straighten past -0.5 rad (-28.6°). The same table in radians; a table
 * already in radians (a fixed release) is left alone. */
function fixPmdKneeLimits() {
  const table = PmdReader._IkAngleLimitTable;
  if (!(table instanceof Map)) return;
  for (const [name, limits] of table) {
    if (limits.some((v) => Math.abs(v) > 2 * Math.PI)) table.set(name, limits.map((v) => (v * Math.PI) / 180));
  }
}

/** True when a VMD's bone keys carry MMD's "physics off" mark (bytes 2-3 of the interpolation block: 0x63 0x0F). */
function hasPhysicsOffMarks(bytes) {
  const view = new DataView(bytes);
  if (bytes.byteLength < 54) return false;
  const count = view.getUint32(50, true);
  for (let i = 0, at = 54; i < count && at + 111 <= bytes.byteLength; i++, at += 111) {
    if (view.getUint8(at + 47 + 2) === 0x63 && view.getUint8(at + 47 + 3) === 0x0f) return true;
  }
  return false;
}

/** Older VMDs hold interpolation bytes where newer ones hold the physics toggle; babylon-mmd 1.3.0 reads those
 * as "physics off" for every bone, and the hair never swings. MMD plays them with physics on: a file without a
 * single "off" mark gets every key on. */
function keepPhysicsOnForOldVmd(animation, bytes) {
  if (hasPhysicsOffMarks(bytes)) return;
  for (const track of [...animation.boneTracks, ...animation.movableBoneTracks]) track.physicsToggles.fill(1);
}

/** PMD "rotation influence" bones as MMD (and PMX Editor's conversion) play them; babylon-mmd 1.3.0 gives type 5
 * (the eyes) its tail bone at the ratio in the IK field, and ignores type 9 (the arm twist helpers). Type 5
 * follows the bone named in its IK field (両目) fully; type 9 follows its tail bone at IK field / 100. */
function fixPmdAppendBones() {
  const convert = PmdReader._ConvertBones;
  if (typeof convert !== "function" || convert.choreocamFixed) return;
  const Flag = PmxObject.Bone.Flag;
  const fixed = function (bones, ...rest) {
    const out = convert.call(this, bones, ...rest);
    for (let i = 0; i < Math.min(bones.length, out.length); i++) {
      const b = bones[i];
      if (b.type === 5 && b.ikIndex >= 0 && b.ikIndex < bones.length) {
        out[i].appendTransform = { parentIndex: b.ikIndex, ratio: 1 };
      } else if (b.type === 9 && b.tailIndex > 0 && b.tailIndex < bones.length) {
        out[i].flag |= Flag.HasAppendRotate;
        out[i].flag &= ~Flag.UseBoneIndexAsTailPosition;
        out[i].appendTransform = { parentIndex: b.tailIndex, ratio: b.ikIndex * 0.01 };
      }
    }
    return out;
  };
  fixed.choreocamFixed = true;
  PmdReader._ConvertBones = fixed;
}

async function main() {
  fixPmdKneeLimits();
  fixPmdAppendBones();
  const manifest = await fetchManifest();
  document.title = manifest.title ? `${manifest.title} · choreocam` : "choreocam player";
  $("title").textContent = manifest.title || "";

  const canvas = $("canvas");
  const engine = new Engine(canvas, true, { preserveDrawingBuffer: true, stencil: true, antialias: true });
  const scene = new Scene(engine);
  scene.clearColor = new Color4(0.16, 0.17, 0.2, 1);
  scene.ambientColor = new Color3(0.5, 0.5, 0.5);

  const hemi = new HemisphericLight("hemi", new Vector3(0, 1, 0), scene);
  hemi.intensity = 0.3;
  const sun = new DirectionalLight("sun", new Vector3(0.5, -1, 1), scene); // MMD's default light and colour
  sun.intensity = 0.7;

  const ground = CreateGround("ground", { width: 120, height: 120 }, scene);
  const groundMat = new StandardMaterial("groundMat", scene);
  groundMat.diffuseColor = new Color3(0.32, 0.33, 0.36);
  groundMat.specularColor = new Color3(0, 0, 0);
  ground.material = groundMat;

  const mmdCamera = new MmdCamera("mmdCamera", new Vector3(0, 10, 0), scene);
  mmdCamera.minZ = 0.1;
  mmdCamera.maxZ = 3000;
  const orbit = new ArcRotateCamera("orbit", -Math.PI / 2, Math.PI / 2.3, 60, new Vector3(0, 10, 0), scene);
  orbit.minZ = 0.1;
  orbit.maxZ = 3000;
  orbit.wheelPrecision = 8;
  orbit.attachControl(canvas, true);

  setStatus("loading the physics runtime…");
  const usePhysics = params.get("physics") !== "0";
  // babylon-mmd's JavaScript runtime: its IK solver is the one choreocam's playback agrees with (the wasm
  // runtime's lands elsewhere when a target is out of reach). Bullet, from the wasm, does the physics.
  let physics = null;
  if (usePhysics) {
    const bullet = new MultiPhysicsRuntime(await GetMmdWasmInstance(new MmdWasmInstanceTypeSPR()));
    bullet.setGravity(new Vector3(0, -98, 0)); // MMD's gravity, in its units
    bullet.register(scene);
    physics = new MmdBulletPhysics(bullet);
  }
  const runtime = new MmdRuntime(scene, physics);
  runtime.loggingEnabled = false;
  let audio = null;
  // The song is the clock. babylon-mmd 1.3.0 follows it only to within 0.05 s (1.5 frames), and at under 20 fps
  // (software GL) its check, made before it adds the frame's time, always finds the motion behind and runs it
  // 10 % fast. So before its step, put its clock (_currentFrameTime, in 30-fps frames) where its step will land
  // on the song's time: one frame's advance (at the rate its rule will choose) before it. Seeks and jumps of
  // over half a second are left to it. The browser test fails if this stops holding.
  scene.onBeforeAnimationsObservable.add(() => {
    if (audio === null || !runtime.isAnimationPlaying || audio.songTime === null) return;
    const step = (scene.getEngine().getDeltaTime() / 1000) * runtime.timeScale;
    const lead = step * 1.1 >= 0.05 && step * 1.1 < 0.5 ? step * 1.1 : step;
    const target = (audio.currentTime - lead) * FPS;
    if (lead < 0.5 && Math.abs(target - runtime._currentFrameTime) < 15) runtime._currentFrameTime = target;
  });
  runtime.register(scene);
  // what the last render showed: its motion frame, and the song's time then (null: silent)
  let clock = { frame: 0, audio: null };
  scene.onBeforeAnimationsObservable.add(() => {
    clock = { frame: runtime.currentFrameTime, audio: audio ? audio.songTime : null };
  });

  let model = null;
  if (manifest.model) {
    const container = await step("model", manifest.model, () => LoadAssetContainerAsync(manifest.model, scene,
      { pluginOptions: { mmdmodel: { loggingEnabled: false } } }));
    container.addAllToScene();
    const mesh = container.meshes[0];
    model = runtime.createMmdModel(mesh, { buildPhysics: usePhysics });
  }

  let danceTracks = null; // the dance's bone tracks, whose per-key physics toggles set the bodies' states
  let fileToggles = null; // the toggles as the file has them, to restore when physics comes back on
  const vmdLoader = new VmdLoader(scene);
  vmdLoader.loggingEnabled = false;
  if (manifest.motion && model) {
    const [bytes, animation] = await step("dance", manifest.motion, async () => {
      const res = await fetch(manifest.motion);
      if (!res.ok) throw new Error(`HTTP ${res.status}`);
      const buffer = await res.arrayBuffer();
      return [buffer, await vmdLoader.loadFromBufferAsync("dance", buffer)];
    });
    keepPhysicsOnForOldVmd(animation, bytes);
    danceTracks = [...animation.boneTracks, ...animation.movableBoneTracks];
    fileToggles = danceTracks.map((t) => Uint8Array.from(t.physicsToggles));
    // the keys' curves are solved by src/bezier.js (babylon-mmd's own solvers, JS and wasm, stop early)
    model.setRuntimeAnimation(model.createRuntimeAnimation(animation));
  }

  let cameraTrack = false;
  let cameraAnimation = null;
  if (manifest.camera) {
    cameraAnimation = await step("camera", manifest.camera, () => vmdLoader.loadAsync("camera", manifest.camera));
    mmdCamera.setRuntimeAnimation(mmdCamera.createRuntimeAnimation(cameraAnimation));
    runtime.addAnimatable(mmdCamera);
    cameraTrack = true;
  }

  if (manifest.music) {
    setStatus("loading the song…");
    const inner = new StreamAudioPlayer(scene);
    inner.preservesPitch = true;
    inner.source = manifest.music;
    audio = new OffsetAudioPlayer(inner, (manifest.music_offset_frames || 0) / FPS);
    await new Promise((resolve) => {
      if (inner.metadataLoaded) resolve();
      else inner.onDurationChangedObservable.addOnce(() => resolve());
      setTimeout(resolve, 10000); // a song the browser cannot decode: play without it
    });
    await runtime.setAudioPlayer(audio);
  }
  if (manifest.frames) runtime.setManualAnimationDuration(Math.max(manifest.frames - 1, runtime.animationFrameTimeDuration));

  // --- the camera's frustum and path, drawn in the orbit view; the path breaks at cuts (a key one frame
  // after the previous one, MMD's convention)
  const pathLines = [];
  let probe = null; // a second camera on the same animation: samples the path (and cameraAt) without a render
  if (cameraTrack) {
    const keys = Array.from(cameraAnimation.cameraTrack.frameNumbers);
    const cutFrames = keys.filter((f, i) => i > 0 && f - keys[i - 1] === 1);
    probe = new MmdCamera("probe", new Vector3(0, 10, 0), scene, false);
    probe.setRuntimeAnimation(probe.createRuntimeAnimation(cameraAnimation));
    const end = mmdCamera.animationFrameTimeDuration;
    const step = Math.max(1, Math.ceil(end / 6000));
    let line = [], c = 0;
    for (let f = 0; f <= end; f += step) {
      while (c < cutFrames.length && cutFrames[c] <= f) { if (line.length > 1) pathLines.push(line); line = []; c++; }
      probe.animate(f);
      line.push(Vector3.FromArray(cameraPose(probe).position));
    }
    if (line.length > 1) pathLines.push(line);
  }
  const path = pathLines.length > 0 ? CreateLineSystem("cameraPath", { lines: pathLines }, scene) : null;
  if (path) path.color = new Color3(0.95, 0.75, 0.2);
  const frustumPoints = () => {
    const pose = cameraPose(mmdCamera);
    const e = Vector3.FromArray(pose.position), r = Vector3.FromArray(pose.right);
    const u = Vector3.FromArray(pose.up), f = Vector3.FromArray(pose.forward);
    const len = 6, h = Math.tan(mmdCamera.fov / 2) * len, w = h * engine.getAspectRatio(mmdCamera);
    const c = e.add(f.scale(len));
    const k = [c.add(r.scale(w)).add(u.scale(h)), c.add(r.scale(-w)).add(u.scale(h)),
      c.add(r.scale(-w)).add(u.scale(-h)), c.add(r.scale(w)).add(u.scale(-h))];
    return [e, k[0], k[1], e, k[2], k[3], e, k[0], k[3], k[2], k[1]];
  };
  let frustum = cameraTrack ? CreateLines("frustum", { points: frustumPoints(), updatable: true }, scene) : null;
  if (frustum) frustum.color = new Color3(1, 0.35, 0.3);

  // --- views
  let view = cameraTrack && params.get("view") !== "orbit" ? "camera" : "orbit";
  const setView = (v) => {
    view = v === "camera" && cameraTrack ? "camera" : "orbit";
    scene.activeCamera = view === "camera" ? mmdCamera : orbit;
    if (path) path.isVisible = view === "orbit";
    if (frustum) frustum.isVisible = view === "orbit";
    $("view").value = view;
  };
  $("view").disabled = !cameraTrack;
  $("view").addEventListener("change", (e) => setView(e.target.value));
  setView(view);

  // --- physics on/off
  const physicsBox = $("physics");
  physicsBox.checked = usePhysics;
  physicsBox.disabled = !usePhysics || model === null;
  // Off: every rigid body follows its bone (the dance's keys set the bodies' states each frame, so the keys'
  // toggles go off too); on: the file's toggles again, bodies restarted from the current pose.
  const setPhysics = (on) => {
    if (!model || !usePhysics) return;
    if (danceTracks !== null) {
      danceTracks.forEach((t, i) => (on ? t.physicsToggles.set(fileToggles[i]) : t.physicsToggles.fill(0)));
    }
    model.rigidBodyStates.fill(on ? 1 : 0);
    if (on) model.initializePhysics();
    physicsBox.checked = on;
  };
  physicsBox.addEventListener("change", (e) => setPhysics(e.target.checked));

  // --- transport: play/pause, seek bar, speed, frame counter, shot strip
  const total = () => Math.max(1, Math.floor(runtime.animationFrameTimeDuration));
  const seek = $("seek");
  const strip = buildShotStrip($("shots"), manifest.shots || [], manifest.cuts || [], () => total(),
    (frame) => runtime.seekAnimation(frame, true));
  let dragging = false;
  seek.addEventListener("input", () => { dragging = true; runtime.seekAnimation(Number(seek.value), true); });
  seek.addEventListener("change", () => { dragging = false; });
  const playButton = $("play");
  const togglePlay = () => (runtime.isAnimationPlaying ? runtime.pauseAnimation() : runtime.playAnimation());
  playButton.addEventListener("click", togglePlay);
  runtime.onPlayAnimationObservable.add(() => { playButton.textContent = "❚❚"; });
  runtime.onPauseAnimationObservable.add(() => { playButton.textContent = "▶"; });
  $("speed").addEventListener("change", (e) => { runtime.timeScale = Number(e.target.value); });
  window.addEventListener("keydown", (e) => {
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
    if (e.code === "Space") { e.preventDefault(); togglePlay(); }
    if (e.code === "ArrowLeft" || e.code === "ArrowRight") {
      const d = (e.code === "ArrowLeft" ? -1 : 1) * (e.shiftKey ? 30 : 1);
      runtime.seekAnimation(Math.round(runtime.currentFrameTime) + d, true);
    }
    if (e.code === "KeyC" && cameraTrack) setView(view === "camera" ? "orbit" : "camera");
  });

  let frames = 0, fpsSince = performance.now(), fps = 0, renders = 0;
  scene.onAfterRenderObservable.add(() => {
    frames++;
    renders++;
    const now = performance.now();
    if (now - fpsSince >= 1000) { fps = frames * 1000 / (now - fpsSince); frames = 0; fpsSince = now; }
    const f = runtime.currentFrameTime;
    seek.max = String(total());
    if (!dragging) seek.value = String(f);
    $("frame").textContent = `${Math.floor(f + 1e-6)} / ${total()}`;
    $("time").textContent = formatTime(f / FPS);
    $("fps").textContent = `${fps.toFixed(0)} fps`;
    strip.update(f);
    if (frustum && view === "orbit") frustum = CreateLines("frustum", { points: frustumPoints(), instance: frustum });
  });

  window.addEventListener("resize", () => engine.resize());
  engine.runRenderLoop(() => scene.render());
  await runtime.seekAnimation(Number(params.get("frame") || 0), true);
  const loadMs = performance.now() - t0;
  setStatus("");

  const rendered = () => new Promise((resolve) => scene.onAfterRenderObservable.addOnce(() => resolve()));
  const settle = async () => { await rendered(); await rendered(); };

  // --- the read-only test hook: reads state, and drives only what a user could click
  window.choreocamPlayer = Object.freeze({
    version: 1,
    loadMs,
    hasCamera: cameraTrack,
    hasPhysics: usePhysics && model !== null,
    frame: () => runtime.currentFrameTime,
    duration: () => runtime.animationFrameTimeDuration,
    playing: () => runtime.isAnimationPlaying,
    audioTime: () => (audio ? audio.songTime : null),
    clock: () => clock, // the motion frame shown by the last render, and the song's time then (null: silent)
    musicOffsetSeconds: () => (audio ? audio.offset : null),
    seek: async (frame) => { await runtime.seekAnimation(frame, true); await settle(); return runtime.currentFrameTime; },
    play: () => runtime.playAnimation(),
    pause: () => runtime.pauseAnimation(),
    setPhysics: (on) => setPhysics(Boolean(on)),
    setView: (v) => setView(v),
    view: () => view,
    camera: () => cameraPose(mmdCamera),
    cameraAt: (frames) => (probe ? frames.map((f) => { probe.animate(f); return cameraPose(probe); }) : null),
    canvasSize: () => [engine.getRenderWidth(), engine.getRenderHeight()],
    boneNames: () => (model ? model.runtimeBones.map((b) => b.name) : []),
    bone: (name) => {
      if (!model) return null;
      const b = model.runtimeBones.find((x) => x.name === name);
      if (!b) return null;
      const v = b.getWorldTranslationToRef(new Vector3());
      return [v.x, v.y, v.z];
    },
    bonePositions: () => (model ? model.runtimeBones.map((b) => {
      const v = b.getWorldTranslationToRef(new Vector3());
      return [v.x, v.y, v.z];
    }) : []),
    fps: () => fps,
    renders: () => renders,
    settle,
  });
  document.body.dataset.ready = "1";
}

main().catch((err) => {
  console.error(err);
  setStatus(`could not load: ${err && err.message ? err.message : err}`, true);
  document.body.dataset.ready = "error";
  window.choreocamPlayer = Object.freeze({ version: 1, error: String(err && err.message ? err.message : err) });
});
