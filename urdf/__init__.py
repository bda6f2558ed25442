"""Mechanism descriptions shipped with haptic-pin (URDF trees and their loop-closure files)."""
