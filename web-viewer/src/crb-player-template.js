/**
 * crb-player-template.js: the shadow DOM of `<crb-player>`: markup and styles. Themable from
 * the page with CSS custom properties on the element (defaults below) and `::part()`:
 *
 *     crb-player { --crb-background: #fff; --crb-accent: #c0392b; height: 480px; }
 *     crb-player::part(controls) { background: none; }
 *
 * Parts: view, poster, controls, options, stats, message, progress.
 */
const css = /* css */`
:host {
	--crb-background: #15181d;
	--crb-panel: rgba(24, 28, 35, 0.88);
	--crb-foreground: #e6e9ef;
	--crb-muted: #9aa3b2;
	--crb-accent: #5aa0ff;
	--crb-button: #2a3140;
	--crb-border: #3b4456;
	--crb-error-background: #3a1d22;
	--crb-error-border: #a23b48;
	--crb-error-foreground: #ffd9de;
	--crb-touch: 44px; /* minimum touch target (Apple HIG, WCAG 2.5.5) */
	--crb-font: 15px/1.3 system-ui, sans-serif;
	display: block;
	position: relative;
	overflow: hidden;
	width: 100%;
	aspect-ratio: 16 / 9;
	background: var(--crb-background);
	color: var(--crb-foreground);
	font: var(--crb-font);
	contain: content;
	color-scheme: dark;
	outline: none;
}
:host(:focus-visible) { outline: 2px solid var(--crb-accent); outline-offset: -2px; }
:host([hidden]) { display: none; }
* { box-sizing: border-box; }
[hidden] { display: none !important; }
#view { position: absolute; inset: 0; touch-action: none; }
#view canvas { display: block; width: 100%; height: 100%; }
#poster { position: absolute; inset: 0; width: 100%; height: 100%; object-fit: contain; pointer-events: none; }

button, select { font: inherit; color: var(--crb-foreground); background: var(--crb-button); border: 1px solid var(--crb-border); border-radius: 8px; min-height: var(--crb-touch); min-width: var(--crb-touch); padding: 0 12px; }
button:active { background: var(--crb-border); }
button:disabled { opacity: 0.5; }
label { display: inline-flex; align-items: center; gap: 6px; color: var(--crb-muted); min-height: var(--crb-touch); }
label.check input { width: 24px; height: 24px; margin: 0; }

#stats-button { position: absolute; top: 8px; right: 8px; }
#stats { position: absolute; top: 60px; right: 8px; background: var(--crb-panel); border-radius: 10px; padding: 8px 12px; font-size: 13px; max-width: calc(100% - 16px); }
#stats dl { display: grid; grid-template-columns: auto auto; gap: 2px 14px; margin: 0; }
#stats dt { color: var(--crb-muted); }
#stats dd { margin: 0; text-align: right; font-variant-numeric: tabular-nums; }

#progress { position: absolute; left: 50%; top: 45%; transform: translate(-50%, -50%); width: min(80%, 360px); text-align: center; }
#progress-track { height: 6px; background: var(--crb-button); border-radius: 3px; overflow: hidden; }
#progress-bar { height: 100%; width: 0; background: var(--crb-accent); transition: width 0.1s; }
#progress-label { display: block; margin-top: 8px; color: var(--crb-muted); font-size: 13px; }

#message { position: absolute; left: 50%; top: 40%; transform: translate(-50%, -50%); width: min(90%, 520px); background: var(--crb-error-background); border: 1px solid var(--crb-error-border); color: var(--crb-error-foreground); border-radius: 10px; padding: 14px 16px; }
#message strong { display: block; margin-bottom: 6px; }
#message code { word-break: break-word; }

#controls { position: absolute; left: 0; right: 0; bottom: 0; display: grid; grid-template-columns: var(--crb-touch) 1fr auto auto auto auto; gap: 8px; align-items: center; padding: 8px 12px; padding-bottom: max(8px, env(safe-area-inset-bottom)); background: var(--crb-panel); }
#play-button, #options-button { padding: 0; font-size: 18px; }
#fit-button, #record-button { padding: 0 10px; }
#frame-label { font-variant-numeric: tabular-nums; color: var(--crb-muted); min-width: 5.5em; text-align: right; }
#options { position: absolute; right: 8px; bottom: calc(var(--crb-touch) + 24px); display: flex; flex-direction: column; align-items: stretch; gap: 4px; padding: 8px 12px; background: var(--crb-panel); border-radius: 10px; max-height: calc(100% - var(--crb-touch) - 32px); overflow-y: auto; }
#options label:not(.check) { justify-content: space-between; gap: 12px; }
#record-button[aria-pressed="true"] { background: var(--crb-error-border); }

/* The timeline: a native range (keyboard, mouse and touch for free), sized for a thumb. */
#timeline { width: 100%; height: var(--crb-touch); margin: 0; background: transparent; -webkit-appearance: none; appearance: none; --buffered: 0%; }
#timeline::-webkit-slider-runnable-track { height: 8px; border-radius: 4px; background: linear-gradient(to right, #6c7a93 var(--buffered), var(--crb-button) var(--buffered)); }
#timeline::-webkit-slider-thumb { -webkit-appearance: none; width: 28px; height: 28px; margin-top: -10px; border-radius: 50%; background: var(--crb-accent); border: 2px solid #fff; }
#timeline::-moz-range-track { height: 8px; border-radius: 4px; background: linear-gradient(to right, #6c7a93 var(--buffered), var(--crb-button) var(--buffered)); }
#timeline::-moz-range-thumb { width: 26px; height: 26px; border-radius: 50%; background: var(--crb-accent); border: 2px solid #fff; }

/* Narrow players (phones): the timeline gets a row of its own, the buttons go below it. */
@container crb (max-width: 600px) {
	#controls { grid-template-columns: var(--crb-touch) 1fr auto auto auto; }
	#timeline { grid-column: 1 / -1; grid-row: 1; }
	#frame-label { text-align: left; font-size: 13px; }
	#stats { left: 8px; right: 8px; }
	#stats dl { grid-template-columns: auto auto auto auto; }
	#options { bottom: calc(2 * var(--crb-touch) + 32px); max-height: calc(100% - 2 * var(--crb-touch) - 40px); }
}
#root { position: absolute; inset: 0; container: crb / inline-size; }
`;

const html = /* html */`
<div id="root">
	<div id="view" part="view" aria-label="3D view"></div>
	<img id="poster" part="poster" alt="" hidden>
	<button id="stats-button" type="button" aria-expanded="false" aria-controls="stats" data-control>Stats</button>
	<aside id="stats" part="stats" hidden>
		<dl>
			<dt>Nodes</dt><dd id="stat-nodes">–</dd>
			<dt>Frames</dt><dd id="stat-frames">–</dd>
			<dt>RBs</dt><dd id="stat-rbs">–</dd>
			<dt>Live CRBs</dt><dd id="stat-crbs">–</dd>
			<dt>UNs</dt><dd id="stat-uns">–</dd>
			<dt>File size</dt><dd id="stat-size">–</dd>
			<dt>Compression</dt><dd id="stat-ratio">–</dd>
			<dt>ε</dt><dd id="stat-eps">–</dd>
			<dt>Decode</dt><dd id="stat-decode">–</dd>
			<dt>FPS</dt><dd id="stat-fps">–</dd>
			<dt>Path</dt><dd id="stat-path">–</dd>
		</dl>
	</aside>
	<div id="progress" part="progress" hidden>
		<div id="progress-track"><div id="progress-bar"></div></div>
		<span id="progress-label">Loading…</span>
	</div>
	<div id="message" part="message" role="alert" hidden></div>
	<div id="options" part="options" hidden>
		<label>Speed
			<select id="speed">
				<option value="0.25">0.25×</option>
				<option value="0.5">0.5×</option>
				<option value="1" selected>1×</option>
				<option value="2">2×</option>
				<option value="4">4×</option>
			</select>
		</label>
		<label>Colour
			<select id="color-mode">
				<option value="original">Original</option>
				<option value="rb">By RB</option>
				<option value="crb">By CRB</option>
				<option value="un">UN vs rigid</option>
			</select>
		</label>
		<label>Camera
			<select id="framing" title="Auto: still on the whole animation when it stays near where it starts, else follows">
				<option value="auto">Auto</option>
				<option value="whole">Whole animation</option>
				<option value="first">First frame</option>
				<option value="follow">Follow</option>
			</select>
		</label>
		<label class="check"><input id="loop" type="checkbox"> Loop</label>
		<label class="check"><input id="flat" type="checkbox"> Faceted</label>
	</div>
	<footer id="controls" part="controls" data-control>
		<button id="play-button" type="button" aria-label="Play">▶</button>
		<input id="timeline" type="range" min="0" max="0" step="1" value="0" aria-label="Frame">
		<span id="frame-label">0 / 0</span>
		<button id="fit-button" type="button" title="Frame the content (or double-click the view)">Fit</button>
		<button id="record-button" type="button" aria-pressed="false" title="Record one loop as a WebM video">Rec</button>
		<button id="options-button" type="button" aria-expanded="false" aria-controls="options" aria-label="Options" title="Options">⋯</button>
	</footer>
</div>
`;

const CrbPlayerTemplate = { css, html };

export { CrbPlayerTemplate };
