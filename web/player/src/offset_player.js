// An audio player on the motion timeline: the song starts at motion time `offset` seconds.
//
// babylon-mmd's runtime keeps the animation in step with an audio player's clock (IPlayer); a
// song that starts later than the motion (or earlier, for a negative offset) needs a clock of its
// own outside the song. Inside the song the clock is the audio element's; outside it a wall
// clock runs on and the audio is silent. Motion time m plays song time m - offset.

import { Observable } from "@babylonjs/core/Misc/observable";

export class OffsetAudioPlayer {
  /**
   * @param {import("babylon-mmd/esm/Runtime/Audio/streamAudioPlayer").StreamAudioPlayer} inner
   * @param {number} offset seconds of motion time before the song's first sample
   */
  constructor(inner, offset) {
    this.inner = inner;
    this.offset = offset;
    this.onDurationChangedObservable = new Observable();
    this.onPlaybackRateChangedObservable = new Observable();
    this.onPlayObservable = new Observable();
    this.onPauseObservable = new Observable();
    this.onSeekObservable = new Observable();
    this._playing = false;
    this._time = 0; // motion seconds while paused, or at the wall-clock anchor
    this._wall = 0; // performance.now() at the anchor
    this._inSong = false;
    this._quiet = 0; // >0 while we drive the inner player ourselves
    inner.onDurationChangedObservable.add(() => this.onDurationChangedObservable.notifyObservers());
    inner.onPlaybackRateChangedObservable.add(() => this.onPlaybackRateChangedObservable.notifyObservers());
    inner.onPauseObservable.add(() => {
      if (this._quiet > 0 || !this._playing || !this._inSong) return;
      // pause events of our own arrive late, when the song is no longer ours to follow (above);
      // else the song ran out, and motion time goes on by the wall clock
      if (this.inner.currentTime < this.inner.duration - 0.1) return;
      this._anchor(this.offset + this.inner.duration);
      this._inSong = false;
    });
  }

  get duration() { return Math.max(0, this.offset + this.inner.duration); }
  get metadataLoaded() { return this.inner.metadataLoaded; }
  get paused() { return !this._playing; }
  get playbackRate() { return this.inner.playbackRate; }
  set playbackRate(v) { this._rebase(); this.inner.playbackRate = v; }
  _setPlaybackRateWithoutNotify(v) { this._rebase(); this.inner._setPlaybackRateWithoutNotify(v); }
  get volume() { return this.inner.volume; }
  set volume(v) { this.inner.volume = v; }

  /** The song's own time in seconds when it is sounding, else null. */
  get songTime() { return this._playing && this._inSong ? this.inner.currentTime : null; }

  get currentTime() {
    if (!this._playing) return this._time;
    if (this._inSong) return this.offset + this.inner.currentTime;
    const t = this._time + (performance.now() - this._wall) / 1000 * this.inner.playbackRate;
    if (this._songCovers(t)) this._enterSong(t);
    return t;
  }

  set currentTime(v) { this._setTime(v); this.onSeekObservable.notifyObservers(); }
  _setCurrentTimeWithoutNotify(v) { this._setTime(v); }

  async play() {
    if (this._playing) return;
    this._playing = true;
    const start = this._setTime(this._time);
    this.onPlayObservable.notifyObservers();
    await start;
  }

  pause() {
    if (!this._playing) return;
    this._time = this.currentTime;
    this._playing = false;
    this._pauseInner();
    this._inSong = false;
    this.onPauseObservable.notifyObservers();
  }

  _songCovers(t) {
    const s = t - this.offset;
    return this.inner.metadataLoaded && s >= 0 && s < this.inner.duration - 1e-3;
  }

  _anchor(t) { this._time = t; this._wall = performance.now(); }

  _rebase() { if (this._playing && !this._inSong) this._anchor(this.currentTime); }

  _pauseInner() {
    if (this.inner.paused) return;
    this._quiet++;
    try { this.inner.pause(); } finally { this._quiet--; }
  }

  _enterSong(t) {
    this._inSong = true;
    this._quiet++;
    this.inner._setCurrentTimeWithoutNotify(t - this.offset);
    const p = this.inner.play();
    this._quiet--;
    return p.catch(() => { this._inSong = false; this._anchor(t); });
  }

  _setTime(t) {
    this._anchor(t);
    if (!this._playing) {
      this._inSong = false;
      const s = Math.min(Math.max(t - this.offset, 0), Math.max(this.inner.duration, 0) || 0);
      this.inner._setCurrentTimeWithoutNotify(s);
      return Promise.resolve();
    }
    if (this._songCovers(t)) {
      if (this._inSong && !this.inner.paused) {
        this.inner._setCurrentTimeWithoutNotify(t - this.offset);
        return Promise.resolve();
      }
      return this._enterSong(t);
    }
    this._pauseInner();
    this._inSong = false;
    return Promise.resolve();
  }
}
