"""Modbus driver (pymodbus 3.16 client): TCP or RTU, register map and scaling from config."""
