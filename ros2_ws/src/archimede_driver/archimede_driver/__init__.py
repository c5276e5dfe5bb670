"""Dynamixel Protocol 2.0 driver for the Archimede motors behind the OpenCR, and a fake bus."""
