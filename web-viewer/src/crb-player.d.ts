// Types of the `<crb-player>` package (crb-player.js, crb-player-element.js).

import type { CrbHeader } from './crb-decoder.js';
export type { CrbHeader };

/** `load`: the file's header is in (frames may still be streaming). */
export interface CrbLoadDetail {
	header: CrbHeader;
}

/** `progress`: bytes or decodable frames grew. Never goes backwards. */
export interface CrbProgressDetail {
	bytesLoaded: number;
	/** null when the server sent no length. */
	bytesTotal: number | null;
	framesReady: number;
	/** 0 until the header is in. */
	frames: number;
	complete: boolean;
}

/** `frame`: a new frame is on screen. */
export interface CrbFrameDetail {
	frame: number;
}

/** `error`: the file could not be (fully) opened; the frames before the damage stay playable. */
export interface CrbErrorDetail {
	type: 'unsupported' | 'network' | 'truncated' | 'format' | 'version' | 'corrupt' | 'too-large' | 'decoder';
	/** The decoder's own message, prefixed with the module that raised it (`crb-decoder: …`). */
	message: string;
}

export interface CrbPlayerStats {
	fileName: string;
	frames: number;
	framesReady: number;
	/** The frame on screen, −1 before the first. */
	frame: number;
	targetFrame: number;
	playing: boolean;
	speed: number;
	loop: boolean;
	colorMode: CrbColorMode;
	shading: 'smooth' | 'flat';
	/** The framing asked for (the `framing` attribute, or 'follow' for a bare `follow`). */
	framing: CrbFraming;
	/** What it came to for this file ('auto' resolved); null before the header. */
	framingUsed: 'whole' | 'first' | 'follow' | null;
	/** Whether the camera follows the content now (framingUsed === 'follow'). */
	follow: boolean;
	complete: boolean;
	bytesLoaded: number;
	bytesTotal: number | null;
	fileBytes: number | null;
	/** Raw float32 size over file size. */
	compression: number | null;
	liveCrb: number | null;
	decodeMs: number | null;
	fps: number;
	/** 'gpu' (rigid bodies moved in the vertex shader) or 'cpu' (fallback); null before the header. */
	path: 'gpu' | 'cpu' | null;
	gpuReason: string | null;
	error: string | null;
	/** performance.now() at the first rendered frame. */
	firstFrameMs: number | null;
	/**
	 * Frames of positions the decoder holds at most when the file is decoded on demand (its
	 * positions take more than the `frame-memory` attribute), or null when every frame is kept.
	 */
	windowFrames: number | null;
	/** The frames whose positions the decoder holds now (to exclusive), when decoded on demand. */
	heldFrames: { from: number; to: number } | null;
	/** The most frames the decoder has held at once (0 when every frame is kept). */
	heldMax: number;
}

export type CrbColorMode = 'original' | 'rb' | 'crb' | 'un';

/**
 * How the camera frames the content. 'whole': the header's box (every frame), still. 'first':
 * frame 0's content, still (what plays may leave the view). 'follow': frame 0's content, then
 * the camera follows the content smoothly (critically damped, frame-rate independent) and
 * backs off as far as needed to keep its box in view; a seek or the loop cuts. 'auto' (the
 * default): 'whole' when the whole animation's box diagonal is at most twice frame 0's, else
 * 'follow'. The user's orbit, zoom and pan are kept in every mode.
 */
export type CrbFraming = 'auto' | 'whole' | 'first' | 'follow';

export declare class CrbPlayer extends HTMLElement {
	/** Players that may hold a WebGL context at once; the one out of view longest gives its back. Default 8. */
	static maxContexts: number;
	/** URL of the `.crb`; changing it opens the new file. */
	src: string;
	/** Start playing once the first frames are in (read when a file opens). */
	autoplay: boolean;
	loop: boolean;
	/** Show the control bar and the stats button. */
	controls: boolean;
	color: CrbColorMode;
	/** 1 = the file's frame rate. */
	speed: number;
	/** Image shown until the first frame is drawn. */
	poster: string;
	/** The camera's framing (attribute `framing`); default 'auto'. Changing the framing in use re-frames. */
	framing: CrbFraming;
	/**
	 * The old switch, kept: `framing === 'follow'` (a `follow` attribute without a `framing`
	 * attribute means 'follow'). Setting true sets framing 'follow'; false removes both
	 * (back to 'auto', which may still follow a far-moving scene: use framing 'first' or
	 * 'whole' for a still camera).
	 */
	follow: boolean;
	shading: 'smooth' | 'flat';
	/**
	 * MiB of decoded positions held at most (`frame-memory`, default 64; read when a file opens):
	 * a file whose positions take more is decoded on demand into a window of frames ahead of
	 * the play head, and frames behind it are decoded again from a checkpoint when asked for.
	 */
	frameMemory: number;
	// Attribute only: `show-stats` (the stats panel starts open), `path="cpu"` (the CPU fallback).
	/** The frame on screen (−1 before the first); setting it seeks. */
	currentFrame: number;
	readonly targetFrame: number;
	readonly frames: number;
	/** Whether the clock runs (false while the player is out of view). */
	readonly playing: boolean;
	readonly stats: CrbPlayerStats;
	play(): void;
	pause(): void;
	/** Resolves once frame `frame` is on screen. */
	seek(frame: number): Promise<void>;
	/**
	 * Frames the current frame's content, or with framingUsed 'whole' the whole animation's
	 * box (also: double-click or double-tap the view).
	 */
	fit(): void;
	/** Opens a File/Blob (a picker, a drop) or a URL without changing `src`. */
	load(source: string | URL | Blob): void;
	/** Records one loop of the canvas as a WebM clip (MediaRecorder). */
	record(): Promise<Blob>;
	/** Frees the worker, WebGL context and buffers now (removing the element does it too). */
	dispose(): void;
	addEventListener<K extends keyof CrbPlayerEventMap>(type: K, listener: (this: CrbPlayer, ev: CrbPlayerEventMap[K]) => unknown, options?: boolean | AddEventListenerOptions): void;
	addEventListener(type: string, listener: EventListenerOrEventListenerObject, options?: boolean | AddEventListenerOptions): void;
}

export interface CrbPlayerEventMap extends HTMLElementEventMap {
	load: CustomEvent<CrbLoadDetail>;
	progress: CustomEvent<CrbProgressDetail>;
	frame: CustomEvent<CrbFrameDetail>;
	ended: CustomEvent<CrbFrameDetail>;
	error: CustomEvent<CrbErrorDetail>;
}

declare global {
	interface HTMLElementTagNameMap {
		'crb-player': CrbPlayer;
	}
	interface HTMLElementEventMap {
		'frame': CustomEvent<CrbFrameDetail>;
		'ended': CustomEvent<CrbFrameDetail>;
	}
}
