/**
 * crb-player.js: the package entry. Defines `<crb-player>` (crb-player-element.js) and exports
 * its class. Loading it twice (two copies of the package) warns and keeps the first definition.
 *
 *     <script type="module" src="crb-player.js"></script>
 *     <crb-player src="scene.crb" autoplay loop controls></crb-player>
 */
import { CrbPlayer } from './crb-player-element.js';

if ( ! customElements.get( 'crb-player' ) ) customElements.define( 'crb-player', CrbPlayer );
else if ( customElements.get( 'crb-player' ) !== CrbPlayer ) console.warn( 'crb-player: already defined by another copy of the package; keeping that one' );

export { CrbPlayer };
