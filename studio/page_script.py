"""The studio's page script: what viser 1.1.1's GUI cannot do, done in the page itself.

viser has no keyboard bindings, its HTML elements and plots send nothing to the server, and a GUI
element's width is the panel's. Its client runs the JavaScript of a `RunJavascriptMessage` (the message
it loads Plotly with), so each tab gets this script when it connects. The script only ever acts through
the GUI's own controls, as a user would, so the server sees ordinary clicks and slider values:

- keys (when no text field or slider has the focus, with the Play tab open): Space clicks the play/pause
  toggle, ←/→ the one-tick steps, Home/End the jumps to the start and the end;
- the phase bands (`bands_html` marks them with data-gs-* attributes) are laid exactly under the tick
  slider's track, and a click on a band seeks to its first tick;
- a click on a plot seeks to the tick at that time, and a cursor line over every plot follows the tick
  slider (the plots' data is sent once per trial; the cursor is not a series);
- fields that act on their value (the candidate id selects) commit it on Enter or on leaving the field,
  not at every keystroke: typing "12" must not select candidate 1 on the way. Their input events are held
  back from viser's client until then.

A seek sets the tick slider's number box (viser sends that value like a typed one).
"""

from __future__ import annotations

import json

import viser
from viser import _messages

_SCRIPT = r"""
(() => {
  const cfg = __CONFIG__;
  if (window.__graspstudio) { window.__graspstudio.cfg = cfg; return; }
  const gs = (window.__graspstudio = { cfg });
  const isField = (el) =>
    !!el && (el.tagName === "INPUT" || el.tagName === "TEXTAREA" || el.tagName === "SELECT" ||
             el.isContentEditable || (el.getAttribute && el.getAttribute("role") === "slider"));
  const shown = (el) => !!el && el.offsetParent !== null;
  const findButton = (labels) => {
    for (const b of document.querySelectorAll("button")) {
      if (labels.includes(b.textContent.trim()) && shown(b)) return b;
    }
    return null;
  };
  const slider = () => document.getElementById(gs.cfg.tick);
  const tickBox = () => {
    const root = slider();
    // The slider's number box (the slider itself holds a hidden input too).
    return root && root.parentElement ? root.parentElement.querySelector("input.mantine-NumberInput-input") : null;
  };
  const bands = () => document.querySelector("[data-gs-bands]");
  gs.currentTick = () => {
    const root = slider();
    const thumb = root && root.querySelector("[role=slider]");
    return thumb ? Number(thumb.getAttribute("aria-valuenow")) : NaN;
  };
  gs.seek = (tick) => {
    const box = tickBox();
    if (!box) return false;
    const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setter.call(box, String(Math.round(tick)));
    box.dispatchEvent(new Event("input", { bubbles: true }));
    return true;
  };
  let handledSpace = false;
  window.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey || isField(event.target)) return;
    const labels = gs.cfg.keys[event.code];
    if (!labels) return;
    const button = findButton(labels);
    if (!button || button.disabled) return;
    event.preventDefault();
    event.stopPropagation();
    handledSpace = event.code === "Space";
    if (!event.repeat || event.code !== "Space") button.click();
  }, true);
  // A focused button would take a Space as a click of its own on key-up: the key was ours.
  window.addEventListener("keyup", (event) => {
    if (event.code === "Space" && handledSpace) { event.preventDefault(); handledSpace = false; }
  }, true);
  document.addEventListener("click", (event) => {
    const band = event.target.closest && event.target.closest("[data-gs-tick]");
    if (band) { event.preventDefault(); gs.seek(Number(band.getAttribute("data-gs-tick"))); return; }
    const over = event.target.closest && event.target.closest(".u-over");
    const strip = bands();
    if (over && strip && Math.abs(event.clientX - (gs.downX ?? event.clientX)) < 3) {
      const rect = over.getBoundingClientRect();
      const time = Math.max(0, (event.clientX - rect.left) / rect.width) * Number(strip.dataset.gsDuration);
      gs.seek(Math.min(Number(strip.dataset.gsTicks), Math.round(time / Number(strip.dataset.gsTickS))));
    }
  }, true);
  document.addEventListener("mousedown", (event) => { gs.downX = event.clientX; }, true);
  const align = () => {
    const strip = bands(), root = slider();
    if (strip && root && shown(root)) {
      const track = root.querySelector(".mantine-Slider-track") || root;
      const a = track.getBoundingClientRect(), b = strip.getBoundingClientRect();
      const margin = parseFloat(strip.style.marginLeft || "0") + (a.left - b.left);
      if (Math.abs(a.left - b.left) > 0.5 || Math.abs(a.width - b.width) > 0.5) {
        strip.style.marginLeft = margin + "px";
        strip.style.width = a.width + "px";
      }
    }
    const tick = gs.currentTick();
    if (!strip || !Number.isFinite(tick)) return;
    const time = tick * Number(strip.dataset.gsTickS), duration = Number(strip.dataset.gsDuration);
    for (const over of document.querySelectorAll(".uplot .u-over")) {
      let line = over.querySelector(".gs-cursor");
      if (!line) {
        line = document.createElement("div");
        line.className = "gs-cursor";
        line.style.cssText = "position:absolute;top:0;bottom:0;width:0;border-left:1px solid #222;pointer-events:none";
        over.appendChild(line);
      }
      line.style.left = (duration > 0 ? Math.min(1, time / duration) * over.clientWidth : 0) + "px";
    }
  };
  gs.align = align;
  setInterval(align, 60);
  // Commit-on-Enter fields: each keystroke's input event stops here (before React's listeners at the
  // page's root), and the field's value goes out as one input event on Enter or when it loses the focus.
  const committed = (el) => !!el && el.tagName === "INPUT" &&
    gs.cfg.enter.some((id) => { const root = document.getElementById(id); return !!root && root.contains(el); });
  let releasing = false;
  const commit = (el) => {
    releasing = true;
    try { el.dispatchEvent(new Event("input", { bubbles: true })); } finally { releasing = false; }
  };
  document.addEventListener("input", (event) => {
    if (!releasing && committed(event.target)) event.stopImmediatePropagation();
  }, true);
  document.addEventListener("keydown", (event) => {
    if (event.key === "Enter" && committed(event.target)) commit(event.target);
  }, true);
  document.addEventListener("focusout", (event) => { if (committed(event.target)) commit(event.target); }, true);
})();
"""


def page_script(*, tick_slider: str, keys: dict[str, tuple[str, ...]], commit_on_enter: tuple[str, ...] = ()) -> str:
    """The script for the studio's tick slider (its GUI id), key bindings (key code -> the labels of the
    button it clicks; the first one shown is clicked) and the fields (GUI ids) that commit on Enter."""
    config = {
        "tick": tick_slider,
        "keys": {code: list(labels) for code, labels in keys.items()},
        "enter": list(commit_on_enter),
    }
    return _SCRIPT.replace("__CONFIG__", json.dumps(config))


def install_page_script(server: viser.ViserServer, source: str) -> None:
    """Run `source` in every tab, now and whenever one connects."""

    def send(client: viser.ClientHandle) -> None:
        # The client's message queue: viser runs a RunJavascriptMessage's source once, on arrival.
        client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))

    server.on_client_connect(send)
