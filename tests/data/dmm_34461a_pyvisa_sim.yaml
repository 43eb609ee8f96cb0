# A pyvisa-sim description of a Keysight 34461A, written for capillab's tests (issue 26): enough
# of the Truevolt SCPI set for the scpi-dmm driver's connect, configure and read, with a real
# SYST:ERR? queue (anything not below is a command error, -113 "Undefined header").
spec: "1.1"
devices:
  keysight 34461a:
    eom:
      ASRL INSTR:
        q: "\n"
        r: "\n"
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
      TCPIP INSTR:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: "SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-113,"Undefined header"'
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,34461A,SIM0000001,A.02.14-02.40-02.14-00.49-01-01"
      - q: "*RST"
      - q: "*CLS"
      - q: "READ?"
        r: "+1.23450000E+00"
    properties:
      configuration:
        default: "AUTO"
        getter:
          q: "CONF?"
          r: '"VOLT {}"'
        setter:
          q: "CONF:VOLT:DC {}"
        specs:
          type: str
      nplc:
        default: 10.0
        getter:
          q: "VOLT:DC:NPLC?"
          r: "{:+.8E}"
        setter:
          q: "VOLT:DC:NPLC {:g}"
        specs:
          valid: [0.02, 0.2, 1.0, 10.0, 100.0]
          type: float
      autozero:
        default: "ON"
        getter:
          q: "VOLT:DC:ZERO:AUTO?"
          r: "{}"
        setter:
          q: "VOLT:DC:ZERO:AUTO {}"
        specs:
          valid: ["ON", "OFF", "ONCE"]
          type: str
      sample_count:
        default: 1
        getter:
          q: "SAMP:COUN?"
          r: "{:+d}"
        setter:
          q: "SAMP:COUN {:d}"
        specs:
          min: 1
          max: 1
          type: int
      trigger_count:
        default: 1
        getter:
          q: "TRIG:COUN?"
          r: "{:+d}"
        setter:
          q: "TRIG:COUN {:d}"
        specs:
          min: 1
          max: 1
          type: int

resources:
  ASRL1::INSTR:
    device: keysight 34461a
  TCPIP0::192.0.2.10::5025::SOCKET:
    device: keysight 34461a
