// An FMU host on FMI4j 0.38.0 (JVM, no Python): tests/test_third_party_host.py.
//
// usage: java Fmi4jHost STEPS H {FMU IN_VRS OUT_VRS}...
//   IN_VRS   comma-separated vr:amplitude; input k is amplitude/2 at initialization, then
//            amplitude * sin((k + 1) 7 t) before each step from t
//   OUT_VRS  comma-separated Real outputs, printed after each step as "OUT MODEL_ID t y..."
//   the inputs used are printed before each step as "IN MODEL_ID t u..." (exact decimal forms)
// Exit status 0 when every call succeeded.
import java.io.File;
import no.ntnu.ihb.fmi4j.FmiStatus;
import no.ntnu.ihb.fmi4j.importer.fmi2.CoSimulationSlave;
import no.ntnu.ihb.fmi4j.importer.fmi2.Fmu;

public class Fmi4jHost {
    static long[] vrs(String list) {
        String[] parts = list.split(",");
        long[] out = new long[parts.length];
        for (int i = 0; i < parts.length; i++) out[i] = Long.parseLong(parts[i].split(":")[0]);
        return out;
    }

    static double[] amplitudes(String list) {
        String[] parts = list.split(",");
        double[] out = new double[parts.length];
        for (int i = 0; i < parts.length; i++) out[i] = Double.parseDouble(parts[i].split(":")[1]);
        return out;
    }

    static void check(boolean ok, String what) {
        if (!ok) {
            System.err.println("FAIL: " + what);
            System.exit(1);
        }
    }

    public static void main(String[] args) throws Exception {
        int steps = Integer.parseInt(args[0]);
        double h = Double.parseDouble(args[1]);
        for (int g = 2; g + 2 < args.length; g += 3) {
            Fmu fmu = Fmu.from(new File(args[g]));
            long[] in = vrs(args[g + 1]);
            double[] amp = amplitudes(args[g + 1]);
            long[] out = vrs(args[g + 2]);
            String id = fmu.getModelDescription().getModelName();
            CoSimulationSlave slave = fmu.asCoSimulationFmu().newInstance();
            check(slave.setupExperiment(0.0, 0.0, 0.0), id + ": setupExperiment");
            check(slave.enterInitializationMode(), id + ": enterInitializationMode");
            double[] u = new double[in.length];
            for (int i = 0; i < in.length; i++) u[i] = 0.5 * amp[i];
            check(slave.writeReal(in, u) == FmiStatus.OK, id + ": writeReal in initialization");
            check(slave.exitInitializationMode(), id + ": exitInitializationMode");
            double[] y = new double[out.length];
            for (int k = 0; k < steps; k++) {
                double t = k * h;
                for (int i = 0; i < in.length; i++) u[i] = amp[i] * Math.sin((i + 1) * 7.0 * t);
                StringBuilder used = new StringBuilder("IN " + id + " " + t);
                for (double v : u) used.append(' ').append(v);
                System.out.println(used);
                check(slave.writeReal(in, u) == FmiStatus.OK, id + ": writeReal");
                check(slave.doStep(t, h), id + ": doStep at " + t);
                check(slave.readReal(out, y) == FmiStatus.OK, id + ": readReal");
                StringBuilder line = new StringBuilder("OUT " + id + " " + (t + h));
                for (double v : y) line.append(' ').append(v);
                System.out.println(line);
            }
            check(slave.terminate(), id + ": terminate");
            slave.close();
            fmu.close();
        }
        System.out.println("ALL 1");
    }
}
