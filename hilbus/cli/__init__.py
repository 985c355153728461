"""What the ecu and plant-emulator command lines share: options, errors, doctor, run info, summaries."""
