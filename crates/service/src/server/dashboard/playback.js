// The playback clock: plays recorded time at a chosen speed from a start time, measured on
// the wall clock (so the speed holds whatever the frame rate), and says when it reaches the
// end of what is recorded. It draws nothing; the page moves its cursor with each tick.

/** The tick while the page is hidden, ms (animation frames stop in a background tab). */
const HIDDEN_TICK_MS = 100;

export class Playback {
  /**
   * `onTick(t_s)`: the time to show now; `onEnd()`: the end of the recorded time was
   * reached (the page decides: follow a live run, or stop); `end()`: the last recorded
   * time, s.
   */
  constructor({ onTick, onEnd, end }) {
    this.onTick = onTick;
    this.onEnd = onEnd;
    this.end = end;
    this.speed = 1;
    this.timer = null;
    this.t = 0;
    this.wall = 0;
  }

  get playing() {
    return this.timer !== null;
  }

  /** Plays from `t_s`. */
  play(t_s) {
    this.stop();
    this.t = t_s;
    this.wall = performance.now();
    this.schedule();
  }

  /** The next tick: at the display's next frame, or on a timer while the page is hidden. */
  schedule() {
    this.timer =
      document.visibilityState === "hidden"
        ? { timeout: setTimeout(() => this.tick(), HIDDEN_TICK_MS) }
        : { frame: requestAnimationFrame(() => this.tick()) };
  }

  stop() {
    if (this.timer !== null) {
      if (this.timer.frame !== undefined) cancelAnimationFrame(this.timer.frame);
      else clearTimeout(this.timer.timeout);
    }
    this.timer = null;
  }

  /** Changes the speed without a jump in time. */
  setSpeed(speed) {
    if (this.playing) this.advance();
    this.speed = speed;
  }

  advance() {
    const now = performance.now();
    this.t += ((now - this.wall) / 1000) * this.speed;
    this.wall = now;
  }

  tick() {
    if (this.timer === null) return;
    this.advance();
    const end = this.end();
    if (this.t >= end) {
      this.t = end;
      this.stop();
      this.onTick(end);
      this.onEnd();
      return;
    }
    this.onTick(this.t);
    if (this.timer !== null) this.schedule();
  }
}
