"""The live half: the haptic loop, its drivers, safety and recording (docs/runtime.md)."""
