"""Serial DAQ driver: rigd's ASCII request/response protocol (PROTOCOL.md) over pyserial."""
