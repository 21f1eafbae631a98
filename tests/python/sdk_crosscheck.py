"""The manufacturer's Python SDK as a second client on the same simulated bus as the
tendon driver: runs the steps it is given and prints what it saw, so the caller can
check that both clients see the same servos and each other's writes.

Usage: sdk_crosscheck.py PORT BAUD STEPS_JSON
Steps: ["ping", id], ["read4", id, addr], ["write1", id, addr, v], ["write4", id, addr, v],
       ["read", id, addr, len], ["sync_read4", addr, [ids]], ["sync_write4", addr, [[id, v], ...]]
Prints one JSON result per step: {"result": comm result, "error": status error, "value": ...}.
"""
import json
import sys

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler


def le4(value):
    value &= 0xFFFFFFFF
    return [value & 0xFF, (value >> 8) & 0xFF, (value >> 16) & 0xFF, (value >> 24) & 0xFF]


def signed32(value):
    return value - (1 << 32) if value >= 1 << 31 else value


def run(port, ph, step):
    kind, args = step[0], step[1:]
    if kind == "ping":
        model, result, error = ph.ping(port, args[0])
        return {"result": result, "error": error, "value": model}
    if kind == "read4":
        value, result, error = ph.read4ByteTxRx(port, args[0], args[1])
        return {"result": result, "error": error, "value": signed32(value)}
    if kind == "write1":
        result, error = ph.write1ByteTxRx(port, args[0], args[1], args[2])
        return {"result": result, "error": error}
    if kind == "write4":
        result, error = ph.write4ByteTxRx(port, args[0], args[1], args[2] & 0xFFFFFFFF)
        return {"result": result, "error": error}
    if kind == "read":
        data, result, error = ph.readTxRx(port, args[0], args[1], args[2])
        return {"result": result, "error": error, "value": list(data)}
    if kind == "sync_read4":
        group = GroupSyncRead(port, ph, args[0], 4)
        for i in args[1]:
            group.addParam(i)
        result = group.txRxPacket()
        values = [signed32(group.getData(i, args[0], 4)) if group.isAvailable(i, args[0], 4) else None
                  for i in args[1]]
        return {"result": result, "error": 0, "value": values}
    if kind == "sync_write4":
        group = GroupSyncWrite(port, ph, args[0], 4)
        for i, v in args[1]:
            group.addParam(i, le4(v))
        return {"result": group.txPacket(), "error": 0}
    raise ValueError("unknown step %r" % (kind,))


def main():
    port_path, baud, steps = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
    port = PortHandler(port_path)
    if not port.openPort() or not port.setBaudRate(baud):
        sys.exit("cannot open %s at %d" % (port_path, baud))
    ph = PacketHandler(2.0)
    out = [run(port, ph, step) for step in steps]
    port.closePort()
    print(json.dumps({"comm_success": COMM_SUCCESS, "steps": out}))


if __name__ == "__main__":
    main()
