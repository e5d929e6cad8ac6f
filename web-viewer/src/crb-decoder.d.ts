/**
 * Types of crb-decoder.js, the WebAssembly `.crb` decoder. See the module's doc comment for
 * the trust statement and size constraints. Errors are `CrbDecoderError`s: their message starts
 * with `crb-decoder: `, and the decoder's own carry its error kind.
 */

/**
 * The decoder's error kinds (`ErrorKind::code` in decoder-wasm/src/error.rs; a test there
 * checks this list against the Rust enum).
 */
export type CrbDecoderErrorKind =
	| 'bad-signature'
	| 'unsupported-version'
	| 'truncated'
	| 'trailing-bytes'
	| 'checksum'
	| 'malformed'
	| 'limit-exceeded'
	| 'bad-request';

/** What the decoder throws; `kind` is absent on errors of the JavaScript wrapper itself. */
export interface CrbDecoderError extends Error {
	kind?: CrbDecoderErrorKind;
}

/**
 * The file header, plus the section sizes of what has arrived: `headerJson()` of
 * decoder-wasm/src/wasm.rs, parsed (a test there checks its keys against this declaration).
 */
export interface CrbHeader {
	/** Number of time steps. */
	frames: number;
	/** Number of nodes (mesh vertices or particles). */
	nodes: number;
	/** Error bound: every decoded position is within eps of the input, scene units. */
	eps: number;
	/** Playback rate, frames per second. */
	frameRate: number;
	/** Scene unit name. */
	units: string;
	/** Bounding box of the input over all frames. */
	bboxMin: [number, number, number];
	bboxMax: [number, number, number];
	/** Number of rigid bodies. */
	rbCount: number;
	/** Number of composite rigid bodies. */
	crbCount: number;
	/** Number of unassigned nodes. */
	unCount: number;
	/** Encoding profile: "default" or "paper". */
	profile: string;
	hasFaces: boolean;
	hasColors: boolean;
	/** Section name and size in bytes, in file order (so far). */
	sections: [string, number][];
}

export class CrbDecoder {
	/** Whether WebAssembly with SIMD is available. */
	static readonly supported: boolean;
	/** Loads the .wasm once (default: ../pkg/crb_decoder_bg.wasm beside the module). */
	static ready(source?: string | URL | Response | BufferSource | WebAssembly.Module): Promise<void>;
	/**
	 * A decoder fed chunk by chunk. With `frameMemoryBytes`, a file whose decoded positions would
	 * take more is decoded on demand into a window of that many bytes (at least one block).
	 */
	static stream(options?: { maxMemoryBytes?: number; frameMemoryBytes?: number }): CrbDecoder;
	/** Opens a complete file; throws on a malformed, corrupt or truncated one. */
	static fromBytes(bytes: Uint8Array): CrbDecoder;
	/** Decodes a small built-in file `runs` times (default 1) so the browser optimises the decoder before a real file arrives; returns the milliseconds spent. */
	static warmUp(runs?: number): number;

	/** Feeds the next chunk. Chainable; throws on malformed data. */
	push(chunk: Uint8Array): this;
	/** Ends the stream; throws 'crb-decoder: truncated file: …' when incomplete. */
	finish(): this;
	readonly hasHeader: boolean;
	readonly isComplete: boolean;
	/** Frames decodable now (0..framesReady-1). */
	readonly framesReady: number;
	readonly header: CrbHeader;
	/** Frames of positions held at most when decoded on demand; null when every frame is kept. */
	readonly windowFrames: number | null;
	/** The frames whose positions are held now (to exclusive). */
	readonly heldFrames: { from: number; to: number };
	/** With a window: decodes the next block ahead of the frame last asked for if it fits; returns whether it did. */
	decodeAhead(): boolean;

	/** RB index per node, 0xFFFFFFFF for an unassigned node. */
	nodeRb(): Uint32Array;
	/** Node index of each unassigned node. */
	unNodes(): Uint32Array;
	/** Frame-0 positions, nodes×3. */
	referencePositions(): Float32Array;
	/** Triangles (faces×3) or null. */
	faces(): Uint32Array | null;
	/** RGB8 per node (nodes×3) or null. */
	colors(): Uint8Array | null;

	/** Frame f's positions (nodes×3) into out; returns out. */
	frameInto<T extends Float32Array>(f: number, out: T): T;
	/** Frame f's RB transforms (rbCount×12, row-major 3×4) into out; returns out. */
	rbTransformsInto<T extends Float32Array>(f: number, out: T): T;
	/** Frame f's UN positions (unCount×3) into out; returns out. */
	unPositionsInto<T extends Float32Array>(f: number, out: T): T;
	/** Live CRB index per RB at frame f into out; returns the live CRB count. */
	rbCrbInto(f: number, out: Uint32Array): number;

	/** Frees the wasm-side memory. */
	dispose(): void;
}
