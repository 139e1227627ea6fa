"""Controller definitions (published, PI, damping, mu), the LTI stepping kernel and the mu design toolchain."""
