"""The embedded procedural HOI generator: objects, actions, inverse kinematics, motion, profiles.

With no dataset release at hand, ``hoilgen render --dataset behave`` (and every other dataset
name) renders sequences from a profile with that dataset's character; ``road`` adds the street
interactions the five datasets lack (cycling, scooters, umbrellas, strollers, luggage).
"""
