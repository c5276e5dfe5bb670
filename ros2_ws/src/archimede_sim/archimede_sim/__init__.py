"""The Archimede 23-DOF Kane model, closing the loop behind the same Dynamixel bus."""
