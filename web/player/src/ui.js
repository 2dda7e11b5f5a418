// The shot strip under the seek bar: one block per shot (its size as colour and label), a tick
// per cut, and the play head. Clicking a block seeks to the shot's first frame.

const SIZE_COLOURS = {
  long: "#4e79a7", full: "#59a14f", medium: "#edc948", closeup: "#f28e2b", face: "#e15759",
};

export function formatTime(seconds) {
  const s = Math.max(0, seconds);
  const m = Math.floor(s / 60);
  return `${m}:${(s - 60 * m).toFixed(2).padStart(5, "0")}`;
}

/**
 * @param {HTMLElement} root
 * @param {{start: number, end: number, size?: string, move?: string, kept?: boolean}[]} shots frames, end exclusive
 * @param {number[]} cuts frames where a new shot starts (used when there is no shot list)
 * @param {() => number} total the timeline's length in frames
 * @param {(frame: number) => void} onSeek
 */
export function buildShotStrip(root, shots, cuts, total, onSeek) {
  root.textContent = "";
  const head = document.createElement("div");
  head.className = "head";
  const blocks = [];
  const place = () => {
    const n = total();
    for (const { el, a, b } of blocks) {
      el.style.left = `${(100 * a) / n}%`;
      el.style.width = `${(100 * Math.max((b === null ? n : b) - a, 0)) / n}%`;
    }
  };
  const add = (a, b, cls, label, colour, title) => {
    const el = document.createElement("div");
    el.className = cls;
    if (colour) el.style.background = colour;
    if (label) el.textContent = label;
    el.title = title;
    el.addEventListener("click", () => onSeek(a));
    root.appendChild(el);
    blocks.push({ el, a, b });
  };
  if (shots.length > 0) {
    for (const s of shots) {
      const label = s.kept ? "kept" : (s.size || "");
      const colour = s.kept ? "#888" : (SIZE_COLOURS[s.size] || "#9c9c9c");
      add(s.start, s.end, "shot", label, colour,
        `frames ${s.start}–${s.end - 1}${s.size ? ` · ${s.size}` : ""}${s.move ? ` · ${s.move}` : ""}`);
    }
  } else {
    const edges = [0, ...cuts.filter((c) => c > 0)];
    edges.forEach((a, i) => {
      const b = i + 1 < edges.length ? edges[i + 1] : null;
      add(a, b, "shot", "", i % 2 ? "#6b7280" : "#4b5563",
        `shot ${i + 1} from frame ${a}`);
    });
  }
  root.appendChild(head);
  place();
  let lastTotal = total();
  return {
    update(frame) {
      const n = total();
      if (n !== lastTotal) { lastTotal = n; place(); }
      head.style.left = `${(100 * frame) / n}%`;
    },
  };
}
