"""The studio's panels, one module each (candidates, playback, authoring, recording, share, sources), each
composed of parts that own their state and receive what they need."""
