"""The manufacturer's Python SDK as a client of `tendon sim`: prints what it saw as JSON.

Usage: sdk_client.py PORT BAUD
"""
import json
import sys
import time

from dynamixel_sdk import (COMM_SUCCESS, GroupBulkRead, GroupSyncRead, GroupSyncWrite, PacketHandler,
                           PortHandler)


def main():
    port_path, baud = sys.argv[1], int(sys.argv[2])
    port = PortHandler(port_path)
    assert port.openPort(), "openPort"
    assert port.setBaudRate(baud), "setBaudRate"
    ph = PacketHandler(2.0)
    out = {}

    found, result = ph.broadcastPing(port)
    out["broadcast_ping"] = {"result": result, "ids": sorted(found.keys()),
                             "models": [found[i][0] for i in sorted(found.keys())]}
    model, result, error = ph.ping(port, 1)
    out["ping"] = {"result": result, "error": error, "model": model}

    result, error = ph.write1ByteTxRx(port, 1, 64, 1)
    out["torque_on"] = {"result": result, "error": error}
    result, error = ph.write1ByteTxRx(port, 1, 9, 10)
    out["eeprom_with_torque"] = {"result": result, "error": error}
    result, error = ph.write4ByteTxRx(port, 1, 116, 1000)
    out["goal"] = {"result": result, "error": error}
    time.sleep(1.5)
    pos, result, error = ph.read4ByteTxRx(port, 1, 132)
    out["present_position"] = {"result": result, "error": error, "value": pos}

    sw = GroupSyncWrite(port, ph, 65, 1)
    for i in (2, 3):
        sw.addParam(i, [1])
    out["sync_write"] = {"result": sw.txPacket()}

    sr = GroupSyncRead(port, ph, 65, 1)
    for i in (1, 2, 3, 4):
        sr.addParam(i)
    result = sr.txRxPacket()
    out["sync_read_led"] = {"result": result, "values": [sr.getData(i, 65, 1) for i in (1, 2, 3, 4)]}

    fr = GroupSyncRead(port, ph, 132, 4)
    for i in (1, 2, 3, 4):
        fr.addParam(i)
    result = fr.fastSyncRead()
    out["fast_sync_read_position"] = {"result": result, "values": [fr.getData(i, 132, 4) for i in (1, 2, 3, 4)]}

    br = GroupBulkRead(port, ph)
    br.addParam(1, 146, 1)
    br.addParam(2, 144, 2)
    result = br.txRxPacket()
    out["bulk_read"] = {"result": result, "temperature": br.getData(1, 146, 1), "voltage": br.getData(2, 144, 2)}

    result, error = ph.reboot(port, 1)
    out["reboot"] = {"result": result, "error": error}
    time.sleep(0.1)
    torque, result, error = ph.read1ByteTxRx(port, 1, 64)
    out["torque_after_reboot"] = {"result": result, "error": error, "value": torque}
    out["comm_success"] = COMM_SUCCESS
    port.closePort()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
