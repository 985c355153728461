"""The bus: opening one from a spec, the DBC file and its codec (E2E CRC and alive counter), receive
supervision, logs, and the bus load the DBC implies."""
