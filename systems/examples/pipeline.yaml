# A minimal system: a source, a scaler and a recorder on one 20 Hz context.
name: pipeline
contexts:
  main: {type: periodic, rate: 20}
components:
  Source0:
    type: ConstantSource
    config: {value: 1.0, step: 1.0}
  Scaler0:
    type: Scaler
    config_file: scaler.conf
  Recorder0:
    type: Recorder
connections:
  - {from: Source0.out, to: Scaler0.inp}
  - {from: Scaler0.out, to: Recorder0.inp, properties: {subscription: new, buffer_length: 1}}
activation_order: [Recorder0, Scaler0, Source0]
