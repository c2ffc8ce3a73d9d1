"""The studio's panels, one module each: candidates, playback, authoring, recording."""
